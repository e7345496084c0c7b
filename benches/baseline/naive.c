/* The naive baseline of issue 5: a single-thread C loop that evaluates S and
 * its gradient at every voxel of each agent's footprint cube (side 2R/h + 1),
 * accumulates the local terms and deposits S*dt. Paper scene: 3 agents,
 * R = 10 m, alpha = 90 deg, 1 m voxels, 200 x 200 x 100 m.
 * Build and run:  gcc -O2 -o /tmp/naive naive.c -lm && /tmp/naive
 * It prints steps per second; `covsim bench` reports covsim's own. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#define NX 200
#define NY 200
#define NZ 100

static float q[NZ][NY][NX];

int main(void) {
    const double R = 10.0, alpha = M_PI / 2, cstar = 0.5, dt = 0.1;
    double p[3][3] = {{80.3, 100.2, 50.1}, {100.3, 100.2, 50.1}, {120.3, 100.2, 50.1}};
    double th[3] = {0.1, -0.2, 0.3}, ps[3] = {0.0, 1.0, 2.0};
    const int steps = 3000;
    double acc = 0.0;
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (int step = 0; step < steps; step++) {
        for (int a = 0; a < 3; a++) {
            double ax[3] = {cos(ps[a]) * cos(th[a]), sin(ps[a]) * cos(th[a]), -sin(th[a])};
            int i0 = (int)floor(p[a][0] - R), j0 = (int)floor(p[a][1] - R), k0 = (int)floor(p[a][2] - R);
            double a1 = 0, a2 = 0, a3 = 0;
            for (int k = k0; k <= k0 + 2 * (int)R; k++)
                for (int j = j0; j <= j0 + 2 * (int)R; j++)
                    for (int i = i0; i <= i0 + 2 * (int)R; i++) {
                        if (i < 0 || j < 0 || k < 0 || i >= NX || j >= NY || k >= NZ) continue;
                        double r[3] = {i + 0.5 - p[a][0], j + 0.5 - p[a][1], k + 0.5 - p[a][2]};
                        double d2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
                        double c1 = R * R - d2;
                        if (c1 <= 0) continue;
                        double d = sqrt(d2);
                        double mu = (r[0] * ax[0] + r[1] * ax[1] + r[2] * ax[2]) / d;
                        if (mu > 1) mu = 1;
                        if (mu < -1) mu = -1;
                        double phi = acos(mu), c2 = alpha - phi, c3 = alpha + phi;
                        if (c2 <= 0) continue;
                        double s = c1 * c2 * c3 / (c2 * c3 + c1 * c3 + c1 * c2);
                        double w = cstar - q[k][j][i];
                        double h1 = w > 0 ? 3 * w * w : 0;
                        double k_ = (1 / (c3 * c3) - 1 / (c2 * c2)) / sqrt(1 - mu * mu + 1e-300);
                        for (int c = 0; c < 3; c++) {
                            double g = s * s / (c1 * c1) * 2 * r[c] + s * s * k_ * (ax[c] - mu * r[c] / d) / d;
                            if (c == 0) a1 += h1 * g; else if (c == 1) a2 += h1 * g; else a3 += h1 * g;
                        }
                        q[k][j][i] += (float)(dt * s);
                    }
            acc += a1 + a2 + a3;
        }
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    double secs = (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec);
    printf("naive C: %d steps in %.3f s = %.0f steps/s (checksum %g)\n", steps, secs, steps / secs, acc);
    return 0;
}
