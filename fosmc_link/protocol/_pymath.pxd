# Python's math functions on C doubles, for the compiled build's typed modules (setup.py):
# inline C, nothing imported at run time, so that both processes' modules may use it.
#
# A typed module's pxd does `cimport fosmc_link.protocol._pymath as math`: its
# `math.cos(x)` and the others below then call C's libm, as CPython's math module does, and
# raise where math raises (a NaN from an argument that is not NaN is math's "math domain
# error"). Every other name of math (tau, isfinite, degrees, ...) stays the Python module's.
from libc cimport math as c


cdef inline double _checked(double r, double x) except? -1.0:
    if c.isnan(r) and not c.isnan(x):
        raise ValueError("math domain error")
    return r


cdef inline double sin(double x) except? -1.0:
    return _checked(c.sin(x), x)


cdef inline double cos(double x) except? -1.0:
    return _checked(c.cos(x), x)


cdef inline double asin(double x) except? -1.0:
    return _checked(c.asin(x), x)


cdef inline double sqrt(double x) except? -1.0:
    return _checked(c.sqrt(x), x)


cdef inline double atan2(double y, double x) noexcept:
    # CPython's m_atan2, case for case: a NaN argument gives math's own NaN
    if c.isnan(x) or c.isnan(y):
        return c.NAN
    if c.isinf(y):
        if c.isinf(x):
            return c.copysign(0.25 * c.M_PI if c.copysign(1.0, x) == 1.0 else 0.75 * c.M_PI, y)
        return c.copysign(0.5 * c.M_PI, y)
    if c.isinf(x) or y == 0.0:
        return c.copysign(0.0 if c.copysign(1.0, x) == 1.0 else c.M_PI, y)
    return c.atan2(y, x)


cdef inline double copysign(double x, double y) noexcept:
    return c.copysign(x, y)


cdef inline double remainder(double x, double y) except? -1.0:
    # CPython's m_remainder on NaNs (the NaN argument itself), then C's for numbers: the
    # remainder is exact, so any correct one gives the same double
    if c.isnan(x):
        return x
    if c.isnan(y):
        return y
    cdef double r = c.remainder(x, y)
    if c.isnan(r):  # x infinite or y zero
        raise ValueError("math domain error")
    return r
