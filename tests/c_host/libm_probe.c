/*
 * libm_probe.c -- the math functions the FMUs import, on 20,000 pseudo-random arguments each:
 * one line per argument, the bit patterns of sin cos atan2 hypot acos log sqrt exp pow fmod
 * fmin fmax in hex. Built for each platform (tests/test_portable_fmus.py), so that a closed
 * loop's difference from Linux can be traced to these functions' last bits.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

static uint64_t state = 88172645463325252ull;

/* xorshift64: the same arguments on every platform */
static double uniform(double lo, double hi)
{
    state ^= state << 13;
    state ^= state >> 7;
    state ^= state << 17;
    return lo + (hi - lo) * (double)(state >> 11) / 9007199254740992.0;
}

static unsigned long long bits(double x)
{
    unsigned long long b;
    memcpy(&b, &x, sizeof b);
    return b;
}

int main(void)
{
    for (int i = 0; i < 20000; i++) {
        const double a = uniform(-10, 10), b = uniform(-10, 10), c = uniform(-1, 1);
        const double p = uniform(1e-6, 10);
        const double values[] = {sin(a), cos(a),   atan2(a, b), hypot(a, b), acos(c),    log(p),
                                 sqrt(p), exp(5 * c), pow(p, c),  fmod(a, p),  fmin(a, b), fmax(a, b)};
        for (size_t k = 0; k < sizeof values / sizeof values[0]; k++)
            printf("%s%llx", k ? " " : "", bits(values[k]));
        printf("\n");
    }
    return 0;
}
