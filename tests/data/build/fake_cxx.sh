#!/bin/sh
# A compiler wrapper for tests/test_build.py: logs every command line to $FGT_LOG; when
# compiling a unit named slow_unit.cpp it touches $FGT_STARTED and sleeps $FGT_DELAY seconds
# first. Then it runs the real compiler, $FGT_REAL_CXX.
printf '%s\n' "$*" >> "$FGT_LOG"
case "$*" in
    *slow_unit.cpp*) touch "$FGT_STARTED"; sleep "$FGT_DELAY" ;;
esac
exec $FGT_REAL_CXX "$@"
