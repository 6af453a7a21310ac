# C types for the compiled build (setup.py): see fosmc_link/control/frames.pxd.
cimport cython
cimport fosmc_link.protocol._pymath as math

@cython.locals(s=cython.double, a=cython.double, b=cython.double, c=cython.double,
               d=cython.double, e=cython.double, f=cython.double)
cpdef tuple _sinusoid_values(double t_s, double start_s, double amplitude,
                             double omega_rad_s, double phase_rad, unit)

@cython.locals(k=cython.long)
cpdef list _sinusoid_steps(long first_step, long n_steps, double dt_s, double start_s,
                           double amplitude, double omega_rad_s, double phase_rad,
                           unit)
