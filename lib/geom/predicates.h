/* Exact geometric predicates (engine-internal).
 *
 * Floating-point filter with an exact fallback in expansion arithmetic
 * (Shewchuk, "Adaptive Precision Floating-Point Arithmetic and Fast Robust
 * Geometric Predicates", 1997): the sign returned is the sign of the exact
 * determinant of the double inputs, barring overflow/underflow (inputs
 * beyond ~1e150 or below ~1e-150 in magnitude are not supported). */
#ifndef CB_PREDICATES_H
#define CB_PREDICATES_H

/* Sign (-1, 0, +1) of det[a-d; b-d; c-d]: positive when d lies below the
 * plane of a, b, c, seen from the side where a, b, c are counter-clockwise. */
int cbi_orient3d(const double a[3], const double b[3], const double c[3], const double d[3]);

/* Sign of det[a-c; b-c] for 2D points: positive when a, b, c turn
 * counter-clockwise. */
int cbi_orient2d(const double a[2], const double b[2], const double c[2]);

/* Does the line through p parallel to coordinate axis `axis` cross triangle
 * t0 t1 t2? Decided exactly on the line moved by the symbolic perturbation
 * (eps, eps^2) in the two other coordinates (Edelsbrunner and Muecke,
 * "Simulation of Simplicity", 1990), so that a line through a shared edge or
 * vertex of a closed surface crosses it exactly once, and a triangle that
 * contains the line's direction is never crossed. Returns +1 or -1 (the
 * orientation of the projected triangle) on a crossing, with bary the
 * barycentric coordinates of the crossing (rounded, >= 0, summing to 1),
 * else 0. */
int cbi_axis_line_crosses(int axis, const double p[3], const double t0[3], const double t1[3],
                          const double t2[3], double bary[3]);

#endif
