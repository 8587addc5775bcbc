# The Edmund NT32-921 achromat (bundled as "doublet") written in the .fx format
// radius thickness material ior abbe housing-radius
#!scale 1.0
65.22    9.60   N-SSK8  1.6177 49.83  20.0
-62.03   4.20   N-SF10  1.7283 28.53  20.0   #!aspheric=0,0,0,0,0
-1240.67 110.947 air                  20.0
