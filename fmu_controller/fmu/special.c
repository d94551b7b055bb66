/* sinc(s) = sin(s)/s and its derivative, accurate at and near 0.
 * Twin of fmu_controller/special.py (same series and limit); tests compare the two. */
#include <math.h>
#include "kernel.h"

#define CTL_SERIES_LIMIT 0.5

double ctl_sinc(double s)
{
    return s == 0.0 ? 1.0 : sin(s) / s;
}

double ctl_dsinc(double s)
{
    static const double c[7] = {
        -1.0 / 3.0, 1.0 / 30.0, -1.0 / 840.0, 1.0 / 45360.0,
        -1.0 / 3991680.0, 1.0 / 518918400.0, -1.0 / 93405312000.0,
    };
    if (fabs(s) < CTL_SERIES_LIMIT) {
        const double s2 = s * s;
        double acc = 0.0;
        for (int k = 6; k >= 0; k--) acc = acc * s2 + c[k];
        return acc * s;
    }
    return (s * cos(s) - sin(s)) / (s * s);
}
