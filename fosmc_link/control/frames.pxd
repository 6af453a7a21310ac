# C types for the compiled build (setup.py): the float helpers' arguments and locals as
# doubles, so that their arithmetic runs unboxed, with the same floats as the source.
cimport cython
cimport fosmc_link.protocol._pymath as math

@cython.locals(sphi=cython.double, cphi=cython.double, cth=cython.double,
               tth=cython.double)
cpdef tuple _euler_rates(double phi, double theta, double p, double q, double r)

@cython.locals(norm=cython.double, roll=cython.double, sp=cython.double,
               pitch=cython.double, yaw=cython.double)
cpdef tuple _euler_floats(double w, double x, double y, double z)

@cython.locals(roll=cython.double, pitch=cython.double, yaw=cython.double)
cpdef tuple state_values_from_wire(time_usec, double n, double e, double d, double vn,
                                   double ve, double vd, double w, double x, double y,
                                   double z, double p, double q, double r)

cpdef tuple _paper_values(double t_s, double n, double e, double d, double vn, double ve,
                          double vd, double roll, double pitch, double yaw, double p,
                          double q, double r)
