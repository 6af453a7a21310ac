# C types for the compiled build (setup.py): see fosmc_link/control/frames.pxd.
cimport cython

cpdef tuple _virtual_floats(double bw, double blw, double dw, double w0, double w1,
                            double w2, double w3)

@cython.locals(a0=cython.double, a1=cython.double, a2=cython.double, a3=cython.double,
               b0=cython.double, b1=cython.double, b2=cython.double, b3=cython.double,
               c0=cython.double, c1=cython.double, c2=cython.double, c3=cython.double,
               d0=cython.double, d1=cython.double, d2=cython.double, d3=cython.double)
cpdef list _inverse_mix(double u0, double u1, double u2, double u3, rows)
