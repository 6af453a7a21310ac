# C types for the compiled build (setup.py): see fosmc_link/control/frames.pxd.
cimport cython

@cython.locals(k=cython.double, th0=cython.double, th1=cython.double, th2=cython.double,
               c0=cython.double, s0=cython.double, c1=cython.double, s1=cython.double,
               c2=cython.double, s2=cython.double, c3=cython.double, s3=cython.double,
               c4=cython.double, s4=cython.double)
cpdef tuple _helix_values(double t, double d, double r, double c, double yaw)
