# C types for the compiled build (setup.py): see fosmc_link/control/frames.pxd.
cimport cython
cimport fosmc_link.protocol._pymath as math

@cython.locals(cr=cython.double, sr=cython.double, cp=cython.double, sp=cython.double,
               cy=cython.double, sy=cython.double)
cpdef tuple kinematics_floats(double lat, double lon, double h, double vn, double ve,
                              double vd, double roll, double pitch, double yaw, double p,
                              double q, double r, double lat0, double lon0, double r_home_m,
                              double cos_lat0, double home_altitude_m)
