# C types for the compiled build (setup.py): see fosmc_link/control/frames.pxd.
cimport cython

@cython.locals(mp=cython.double, mv=cython.double, mr=cython.double)
cpdef bint plausible_values(double x, double y, double z, double vx, double vy, double vz,
                            double w, double a, double b, double c, double p, double q,
                            double r)
