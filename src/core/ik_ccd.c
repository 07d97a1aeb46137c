/* ik_ccd.c - cyclic coordinate descent.
 *
 * Each iteration visits the pivots from the end effector back to the base;
 * at each it turns the rest of the chain about the pivot so that the
 * pivot→end direction points along pivot→target (axis from the cross
 * product, angle from the dot product, via quat_from_to, which handles the
 * parallel and anti-parallel cases). Limits are applied right after each
 * turn, so every intermediate pose respects them.
 */
#include "ik_internal.h"

#include "quat.h"

void ik_solve_ccd(ik_chain *chain, const ik_options *options, const double target[3],
                  int max_iterations, double tolerance, ik_result *result)
{
    (void)options;
    if (result->reached)
        return;
    int p = chain->pivot_count;
    const double *end = chain->points + 3 * p;
    for (int iteration = 0; iteration < max_iterations; iteration++) {
        for (int i = p - 1; i >= 0; i--) {
            const double *pivot = chain->points + 3 * i;
            double to_end[3], to_target[3], dq[4];
            vec3_sub(to_end, end, pivot);
            vec3_sub(to_target, target, pivot);
            double le = vec3_length(to_end), lt = vec3_length(to_target);
            /* a zero-length arm or a target on the pivot gives no direction */
            if (le < 1e-12 || lt < 1e-12)
                continue;
            quat_from_to(dq, to_end, to_target);
            ik_rotate_bodies(chain, i, dq);
            ik_limit_pivot(chain, i);
        }
        if (ik_record(chain, target, iteration, tolerance, result))
            return;
    }
}
