# C types for the compiled build (setup.py): see fosmc_link/control/frames.pxd.
cimport cython
cimport fosmc_link.protocol._pymath as math

@cython.locals(er=cython.double, ei=cython.double, a=cython.double, b2r=cython.double,
               b2i=cython.double, b3r=cython.double, b3i=cython.double, b4r=cython.double,
               b4i=cython.double)
cpdef tuple _phasor_derivatives(double th0, double th1, double th2, double th3, double th4)
