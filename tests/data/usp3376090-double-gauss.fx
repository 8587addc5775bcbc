# usp 3376090: modified 4-member gaussian projection objective (prescription as in
# hanatos/lensoptics lenses/double_gauss.fx; patent data)
33.14     7.43 abbe 1.62   60.3     20.0
83.45     0.14 air                  20.0
29.71     6.29 abbe 1.7506 27.8     15.0
20.74    12.03 air                  15.0
10000000 12.03 iris                 12.0
-22.06   1.43  abbe 1.7200 29.3     15.0
72.28    9.06  abbe 1.7200 47.5     15.0
-30.86   0.14  air                  15.0
-331.43  6.03  abbe 1.7506 27.8     20.0
-59.45   71.0  air                  20.0

