"""Incremental half-plane projection in the plane: RVO2's linear programs 1, 2 and 3.

Shared by ORCA (SPEC 4 `orca`) and CBC (SPEC 4 `cbc`). The algorithm is RVO2's (van den Berg et
al., `Agent.cc`): add the half-planes one by one; when the current optimum violates half-plane i,
the new optimum lies on line i and is found by a 1-D program on that line (linear program 1).

API (all `@ti.func`, inlined; `lines` and `proj_lines` are `ti.template()` fields):

  Lines:  `lines[s, k]` = vec4(point.x, point.y, direction.x, direction.y), the direction of unit
          length. The ALLOWED side is to the LEFT of the direction: v is admissible for line k iff
          det(direction, point - v) <= 0 (RVO2's test; `det(a, b) = a.x b.y - a.y b.x`).
          The field has shape [S, L]; L is the fixed capacity (`L` = K + 4 for the swarm state's `lines`).
          Writing line L or beyond is an error: callers prove their count statically with
          `check_capacity` (and `store_line` asserts in debug mode); nothing is ever dropped.

  make_line(point, direction) -> vec4
  store_line(lines, s, k, point, direction)            write line k of swarm s
  box_lines(lines, s, first, half_width) -> i32         the 4 lines |x| <= w, |y| <= w at
                                                        k = first .. first+3; returns first + 4
  check_capacity(lines, n_max)                          compile-time: L >= n_max (static_assert)

  linear_program1(lines, s, line_no, radius, opt_velocity, direction_opt) -> (ok, result)
      internal: the best point on line `line_no` subject to lines 0 .. line_no-1 and the disc
      |v| <= radius. ok (i32) is 0 when infeasible (then `result` means nothing: the caller keeps
      its previous optimum, as RVO2 does).

  linear_program1_box(lines, s, line_no, line, half_width, opt_velocity)
      -> (ok, result, sharp, partner)
      linear_program1 (closest point, radius 2 * half_width) on line `line_no` (its vec4 `line`)
      when lines 0-3 are `box_lines(lines, s, 0, half_width)`: the box's four bounds are
      computed analytically, with bit for bit the operations linear_program1 does on them, and
      the disc is left out (it never binds inside the box); the same (ok, result), see its doc.
      sharp (u1): no bound came from a line (or box side) within RVO_EPSILON of parallel, so
      every one of lines 0 .. line_no-1 bounded t exactly (CBC's check shortcut relies on it);
      partner (i32): the line whose bound the result was clamped to (-1: none, the foot of the
      perpendicular, or a bound of the disc's chord).

  linear_program2(lines, s, n_lines, radius, opt_velocity, direction_opt) -> (result, line_fail)
      The point of the disc |v| <= radius inside half-planes 0 .. n_lines-1 that is closest to
      `opt_velocity` (direction_opt = False), or extreme in the unit direction `opt_velocity`
      (direction_opt = True). result: vec2; line_fail: i32, == n_lines on success, otherwise the
      index of the first half-plane that could not be satisfied, and `result` is the optimum of
      lines 0 .. line_fail-1 (what linear_program3 starts from).
      `direction_opt` is a compile-time Python bool (ti.template()).
      With direction_opt = False this is the exact Euclidean projection of `opt_velocity` onto
      the convex polygon (half-planes and disc): for CBC, add `box_lines` and pass a radius
      larger than the box's half-diagonal (e.g. 2 * half_width), so that the disc never binds.

  linear_program3(scratch, s, n_lines, begin_line, radius, result) -> result
      When linear_program2 fails at `begin_line` (its `result`): the velocity that minimises the
      largest violation of half-planes begin_line .. n_lines-1 (RVO2's linear program 3, no
      obstacle lines). `scratch` (ti.template()) holds two fields of the same capacity: the
      lines in `scratch.lines` and the projected lines' scratch in `scratch.proj_lines` (the
      swarm state is such a holder).

Call these from inside the kernel's (parallel) swarm loop: the programs `break` out of their
loops, which Taichi forbids in a kernel's outermost loop. One thread owns swarm s's scratch rows.

Units are the caller's (velocities for ORCA, accelerations for CBC). Precision follows the
kernel's default float; RVO_EPSILON is RVO2's 1e-5 parallelism threshold.
"""

import taichi as ti

from .common import real

vec2 = ti.math.vec2
vec4 = ti.math.vec4

RVO_EPSILON = 1e-5


@ti.func
def det(a, b):
    """The determinant of the 2x2 matrix with columns a, b (cross product's z component)."""
    return a[0] * b[1] - a[1] * b[0]


@ti.func
def make_line(point, direction):
    """vec4(point, direction) as stored in a lines field."""
    return vec4(point[0], point[1], direction[0], direction[1])


@ti.func
def check_capacity(lines: ti.template(), n_max: ti.template()):
    """Compile-time proof that `lines` holds `n_max` lines per swarm (an error otherwise)."""
    ti.static_assert(lines.shape[1] >= n_max, "half-plane scratch capacity exceeded")


@ti.func
def store_line(lines: ti.template(), s, k, point, direction):
    """lines[s, k] = (point, direction); k must be below the capacity (asserted in debug mode)."""
    assert k < lines.shape[1], "half-plane scratch capacity exceeded"
    lines[s, k] = make_line(point, direction)


@ti.func
def box_lines(lines: ti.template(), s, first, half_width):
    """The square |x| <= w, |y| <= w as 4 half-planes at k = first .. first+3; returns first + 4."""
    w = half_width
    # right side x <= w: upwards through (w, 0)
    store_line(lines, s, first, vec2(w, 0.0), vec2(0.0, 1.0))
    # top side y <= w: leftwards through (0, w)
    store_line(lines, s, first + 1, vec2(0.0, w), vec2(-1.0, 0.0))
    # left side x >= -w: downwards through (-w, 0)
    store_line(lines, s, first + 2, vec2(-w, 0.0), vec2(0.0, -1.0))
    # bottom side y >= -w: rightwards through (0, -w)
    store_line(lines, s, first + 3, vec2(0.0, -w), vec2(1.0, 0.0))
    return first + 4


@ti.dataclass
class Bounds:
    """Linear program 1's interval [lo, hi] of t on a line (a kernel local), with ok (i32, 0:
    empty), sharp (u1: no bound so far came from a line within RVO_EPSILON of parallel, each
    bounded t by its own crossing) and the lines whose bounds lo and hi are (lo_line, hi_line,
    i32; -1: none)."""
    lo: real
    hi: real
    ok: ti.i32
    sharp: ti.u1
    lo_line: ti.i32
    hi_line: ti.i32


@ti.func
def bound_by_lines(lines: ti.template(), s, first, line_no, line, interval):
    """Linear program 1's pass over lines first .. line_no-1: the interval (vec2 [t_left,
    t_right]) of point + t direction (`line` = vec4(point, direction)) narrowed by each of them.
    -> (ok, interval), ok = 0 when empty."""
    b = bound_by_lines_sharp(lines, s, first, line_no, line,
                             Bounds(lo=interval[0], hi=interval[1], ok=1, sharp=True, lo_line=-1,
                                    hi_line=-1))
    return b.ok, vec2(b.lo, b.hi)


@ti.func
def bound_by_lines_sharp(lines: ti.template(), s, first, line_no, line, bounds):
    """bound_by_lines on a Bounds (`bounds`, ok = 1), keeping its sharp and its bounds' lines up
    to date. -> Bounds."""
    point = line.xy
    direction = line.zw
    b = bounds
    for i in range(first, line_no):
        other = lines[s, i]
        denominator = det(direction, other.zw)
        numerator = det(other.zw, point - other.xy)
        if ti.abs(denominator) <= RVO_EPSILON:
            # lines line_no and i are (almost) parallel
            b.sharp = False
            if numerator < 0.0:
                b.ok = 0
                break
        else:
            t = numerator / denominator
            if denominator >= 0.0:
                # line i bounds line line_no on the right
                if t < b.hi:
                    b.hi_line = i
                b.hi = ti.min(b.hi, t)
            else:
                # line i bounds line line_no on the left
                if t > b.lo:
                    b.lo_line = i
                b.lo = ti.max(b.lo, t)
            if b.lo > b.hi:
                b.ok = 0
                break
    return b


@ti.func
def closest_on_segment(point, direction, opt_velocity, t_left, t_right):
    """The point of point + t direction, t in [t_left, t_right], closest to opt_velocity."""
    out = point
    t = direction.dot(opt_velocity - point)
    if t < t_left:
        # closest point clamped to the left end
        out = point + t_left * direction
    elif t > t_right:
        # closest point clamped to the right end
        out = point + t_right * direction
    else:
        # closest point: the foot of the perpendicular
        out = point + t * direction
    return out


@ti.func
def linear_program1(lines: ti.template(), s, line_no, radius, opt_velocity,
                    direction_opt: ti.template()):
    """The optimum on line `line_no` within lines 0 .. line_no-1 and the disc. -> (ok, result);
    result is the line's point when infeasible (ok = 0: the caller keeps its own optimum)."""
    line = lines[s, line_no]
    point = line.xy
    direction = line.zw
    ok = 1
    out = point
    dot_product = point.dot(direction)
    discriminant = dot_product * dot_product + radius * radius - point.dot(point)
    if discriminant < 0.0:
        # the disc lies entirely outside line line_no
        ok = 0
    else:
        sqrt_discriminant = ti.sqrt(discriminant)
        ok, interval = bound_by_lines(lines, s, 0, line_no, line,
                                      vec2(-dot_product - sqrt_discriminant,
                                           -dot_product + sqrt_discriminant))
        t_left = interval[0]
        t_right = interval[1]
        if ok != 0:
            if ti.static(direction_opt):
                if opt_velocity.dot(direction) > 0.0:
                    # optimise direction: take the right extreme
                    out = point + t_right * direction
                else:
                    # optimise direction: take the left extreme
                    out = point + t_left * direction
            else:
                out = closest_on_segment(point, direction, opt_velocity, t_left, t_right)
    return ok, out


@ti.func
def slab_bounds(p, d, w, bounds, sides: ti.template()):
    """One axis of linear_program1_box: `bounds` (a Bounds) narrowed by the box lines |x| <= w
    (p, d: the line's point and direction component on that axis; sides: the indices of the box
    lines x <= w and x >= -w, for the bounds' lines). -> Bounds; not sharp when the line is
    within RVO_EPSILON of parallel to the sides (they then bound nothing).

    linear_program1 on the box lines x <= w (through (w, 0), direction (0, 1)) and x >= -w
    (through (-w, 0), direction (0, -1)) computes denominators d and -d, numerators
    0 (p_y - 0) - 1 (p_x - w) = w - p_x and 0 (p_y - 0) + 1 (p_x + w) = p_x + w exactly (the
    products by 0 and 1 are exact, fl(-(p - w)) = fl(w - p)), hence t = (w - p)/d and
    (p + w)/(-d): the same divisions as here (likewise the y lines)."""
    b = bounds
    if ti.abs(d) <= RVO_EPSILON:
        # the line is (almost) parallel to both sides: outside one of them, no point
        b.sharp = False
        if w - p < 0.0 or p + w < 0.0:
            b.ok = 0
    else:
        t_a = (w - p) / d
        t_b = (p + w) / (-d)
        if d >= 0.0:
            if t_a < b.hi:
                b.hi_line = sides[0]
            if t_b > b.lo:
                b.lo_line = sides[1]
            b.hi = ti.min(b.hi, t_a)
            b.lo = ti.max(b.lo, t_b)
        else:
            if t_a > b.lo:
                b.lo_line = sides[0]
            if t_b < b.hi:
                b.hi_line = sides[1]
            b.lo = ti.max(b.lo, t_a)
            b.hi = ti.min(b.hi, t_b)
    return b


@ti.func
def linear_program1_box(lines: ti.template(), s, line_no, line, half_width, opt_velocity):
    """linear_program1(lines, s, line_no, 2 half_width, opt_velocity, False) when lines
    0-3 are box_lines(lines, s, 0, half_width) and `line` is line `line_no`, its point the foot
    of the perpendicular from the origin (as CBC's lines are). -> (ok, result, sharp, partner),
    sharp as bound_by_lines_sharp's, the box sides included (slab_bounds); partner the line (box
    sides 0-3 included) whose bound closest_on_segment clamped to, -1 for none.

    The same answer bit for bit: linear_program1's bounds from the box lines are those of
    slab_bounds, and min/max do not depend on the order they come in (its early breaks only stop
    once the answer is known). Its disc bounds never decide: the box lies inside the disc
    |v| <= 2 w with a margin of (2 - sqrt 2) w, so on a line that meets the box the box's
    bounds are the tighter ones (here as there the disc's chord, or the wider interval that
    replaces it, holds the box's chord), and on a line that misses the disc (discriminant < 0:
    its distance from the origin is at least about 2 w) the box's bounds are empty too, or,
    when the line is within RVO_EPSILON of parallel to a side, it lies beyond that side (the
    parallel test fails). Lines 4 .. line_no-1 are treated exactly as linear_program1 treats
    them."""
    w = half_width
    point = line.xy
    direction = line.zw
    ok = 1
    out = point
    # start from the chord of the disc |v| <= 2 w widened to -dot +- 2 w (no square root): it
    # holds the box's chord, so it never decides either
    dot_product = point.dot(direction)
    # box lines (box_lines): 0 x <= w, 1 y <= w, 2 x >= -w, 3 y >= -w
    b = Bounds(lo=-dot_product - 2.0 * w, hi=-dot_product + 2.0 * w, ok=1, sharp=True,
               lo_line=-1, hi_line=-1)
    b = slab_bounds(point[0], direction[0], w, b, (0, 2))
    b = slab_bounds(point[1], direction[1], w, b, (1, 3))
    if b.lo > b.hi:
        b.ok = 0
    if b.ok != 0:
        b = bound_by_lines_sharp(lines, s, 4, line_no, line, b)
    partner = -1
    if b.ok != 0:
        out = closest_on_segment(point, direction, opt_velocity, b.lo, b.hi)
        t = direction.dot(opt_velocity - point)  # closest_on_segment's choice
        if t < b.lo:
            partner = b.lo_line
        elif t > b.hi:
            partner = b.hi_line
    ok = b.ok
    sharp = b.sharp
    return ok, out, sharp, partner


@ti.func
def linear_program2(lines: ti.template(), s, n_lines, radius, opt_velocity,
                    direction_opt: ti.template()):
    """Optimum inside half-planes 0 .. n_lines-1 and the disc |v| <= radius. -> (result, line_fail)."""
    result = vec2(0.0, 0.0)
    if ti.static(direction_opt):
        # optimise direction: opt_velocity has unit length
        result = opt_velocity * radius
    elif opt_velocity.dot(opt_velocity) > radius * radius:
        # optimise closest point, target outside the disc
        result = opt_velocity.normalized() * radius
    else:
        # optimise closest point, target inside the disc
        result = opt_velocity
    line_fail = n_lines
    for i in range(n_lines):
        line = lines[s, i]
        if det(line.zw, line.xy - result) > 0.0:
            # the result violates line i: the new optimum lies on line i
            ok, new_result = linear_program1(lines, s, i, radius, opt_velocity, direction_opt)
            if ok == 0:
                line_fail = i
                break
            result = new_result
    return result, line_fail


@ti.func
def linear_program3(scratch: ti.template(), s, n_lines, begin_line, radius, result):
    """Minimise the largest violation of lines begin_line .. n_lines-1 (RVO2's LP 3), starting
    from linear_program2's `result`, in `scratch.lines` (with `scratch.proj_lines` for the
    projected lines). -> result."""
    lines = ti.static(scratch.lines)
    proj_lines = ti.static(scratch.proj_lines)
    out = result
    distance = 0.0
    for i in range(begin_line, n_lines):
        line_i = lines[s, i]
        if det(line_i.zw, line_i.xy - out) > distance:
            # the result violates line i by more than the current distance
            n_proj = 0
            for j in range(i):
                line_j = lines[s, j]
                determinant = det(line_i.zw, line_j.zw)
                point = vec2(0.0, 0.0)
                keep = True
                if ti.abs(determinant) <= RVO_EPSILON:
                    if line_i.zw.dot(line_j.zw) > 0.0:
                        # lines i and j are parallel and point the same way: no bisector
                        keep = False
                    else:
                        # lines i and j are parallel and opposite: the midline
                        point = 0.5 * (line_i.xy + line_j.xy)
                else:
                    # lines i and j cross: the bisector passes through the crossing
                    point = line_i.xy + (det(line_j.zw, line_i.xy - line_j.xy) / determinant) \
                        * line_i.zw
                if keep:
                    proj_lines[s, n_proj] = make_line(point, (line_j.zw - line_i.zw).normalized())
                    n_proj += 1
            opt = vec2(-line_i.w, line_i.z)
            new_result, fail = linear_program2(proj_lines, s, n_proj, radius, opt, True)
            if fail >= n_proj:
                # the projected program succeeded (otherwise keep the old result: round-off)
                out = new_result
            distance = det(line_i.zw, line_i.xy - out)
    return out
