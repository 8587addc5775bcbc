"""The fuzz harness: seeded mutants of real files for every reader and odd values for every
numeric CLI option, each case run in a child process under a memory limit and a timeout
(see runner.py)."""
