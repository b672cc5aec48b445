"""Scalar kernel of the head's kinematics and dynamics: plain floats, the plants' hot path.

Pose coordinates x = (alpha, beta, zp) [rad, rad, m]; the platform orientation is
R = Rx(alpha) Ry(beta), its centre P = -zp n with n = R ez, the tool tip T = -(zp + Ld) n.
Every expression here is derived in docs/model.md; numpy is not used because the per-call
overhead of small-array numpy exceeds the arithmetic by an order of magnitude.
"""

from __future__ import annotations

from math import cos, radians, sin, sqrt

from .params import MachineParams

__all__ = ['JOINT_ANGLES_DEG', 'HeadKernel', 'saturate']

#: Angular positions theta_i of the joints B_i and b_i about Z, i = 1, 2, 3 [deg].
JOINT_ANGLES_DEG = (210.0, 90.0, 330.0)

Vec = tuple[float, float, float]
Terms = tuple[tuple[float, ...], Vec, Vec, list[float], list[Vec], list[float], list[float]]


class HeadKernel:
    """Closed-form kinematics and Lagrangian dynamics terms of one machine description."""

    __slots__ = (
        'a0',
        'a1',
        'a2',
        'base',
        'bk0',
        'bk1',
        'c2',
        'ck',
        'cstop',
        'd0',
        'd1',
        'dk',
        'fmax',
        'g',
        'ix',
        'iy',
        'iz',
        'joints',
        'kc',
        'kstop',
        'ld',
        'lmax',
        'lmin',
        'm1c1',
        'm2',
        'plat',
    )

    def __init__(self, p: MachineParams) -> None:
        th = [radians(a) for a in JOINT_ANGLES_DEG]
        self.base = tuple((p.r1_m * cos(t), p.r1_m * sin(t)) for t in th)
        self.plat = tuple((p.r2_m * cos(t), p.r2_m * sin(t)) for t in th)
        self.joints = tuple((bx, by, px, py)
                            for (bx, by), (px, py) in zip(self.base, self.plat, strict=True))
        self.ld = p.tool_length_m
        self.g = p.gravity_m_s2
        m1, c1 = p.cylinder_mass_kg, p.cylinder_com_m
        self.m1c1 = m1 * c1
        self.m2, self.c2 = p.piston_mass_kg, p.piston_com_m
        # Rod: T = m2/2 Ldot^2 + K(L)/2 |udot|^2, K = kc + m2 (L - c2)^2.
        self.kc = m1 * c1 * c1 + p.cylinder_inertia_kg_m2 + p.piston_inertia_kg_m2
        # Bodies on the chain axis, centre of mass at rho = a + k zp below A1 along n:
        # platform (a = com offset, k = 1), guide (a = chain com, k = 0), payload (a = Ld, k = 1).
        bodies = ((p.platform_mass_kg, p.platform_com_offset_m, 1.0),
                  (p.chain_mass_kg, p.chain_com_m, 0.0),
                  (p.payload_mass_kg, p.tool_length_m, 1.0))
        # sum m rho^2 = a0 + a1 zp + a2 zp^2; sum m rho k = bk0 + bk1 zp; sum m k^2 = ck;
        # sum m rho = d0 + d1 zp; sum m k = dk.
        self.a0 = sum(m * a * a for m, a, _ in bodies)
        self.a1 = sum(2.0 * m * a * k for m, a, k in bodies)
        self.a2 = sum(m * k * k for m, _, k in bodies)
        self.bk0 = sum(m * a * k for m, a, k in bodies)
        self.bk1 = sum(m * k * k for m, _, k in bodies)
        self.ck = self.bk1
        self.d0 = sum(m * a for m, a, _ in bodies)
        self.d1 = sum(m * k for m, _, k in bodies)
        self.dk = self.d1
        ip, ic = p.platform_inertia_kg_m2, p.chain_inertia_kg_m2
        self.ix, self.iy, self.iz = ip[0] + ic[0], ip[1] + ic[1], ip[2] + ic[2]
        self.lmin, self.lmax = p.rod_length_min_m, p.rod_length_max_m
        self.kstop, self.cstop = p.end_stop_stiffness_n_m, p.end_stop_damping_n_s_m
        self.fmax = p.rod_force_max_n

    # -- kinematics -------------------------------------------------------------------------

    def rod_lengths(self, a: float, b: float, z: float
                    ) -> tuple[list[float], list[Vec], list[float]]:
        """Rod lengths L_i [m], the rows dL_i/dx of the rod Jacobian, and u_z of each rod.

        The joint-point formulas are those of :meth:`_terms` (kept lean here for the
        forward kinematics' iteration).
        """
        sa, ca, sb, cb = sin(a), cos(a), sin(b), cos(b)
        sasb, sacb, casb, cacb = sa * sb, sa * cb, ca * sb, ca * cb
        zsb, zcb, zsacb, zcacb = z * sb, z * cb, z * sacb, z * cacb
        zsasb, zcasb = z * sasb, z * casb
        lengths, rows, uzs = [], [], []
        for bx, by, px, py in self.joints:
            wy = px * sasb + py * ca + zsacb
            wz = py * sa - px * casb - zcacb
            dx, dy = px * cb - zsb - bx, wy - by
            ln = sqrt(dx * dx + dy * dy + wz * wz)
            ux, uy, uz = dx / ln, dy / ln, wz / ln
            lengths.append(ln)
            rows.append((uz * wy - uy * wz,
                         ux * (-px * sb - zcb) + uy * (px * sacb - zsasb)
                         + uz * (zcasb - px * cacb),
                         -ux * sb + uy * sacb - uz * cacb))
            uzs.append(uz)
        return lengths, rows, uzs

    def rod_motion(self, a: float, b: float, z: float, da: float, db: float, dz: float
                   ) -> tuple[list[float], list[Vec], list[float], list[float]]:
        """Rod lengths [m], Jacobian rows, rates [m/s] and bias accelerations Jdot xdot [m/s^2]."""
        terms = self.trig_terms(sin(a), cos(a), sin(b), cos(b), z, da, db, dz)
        return terms[3], terms[4], terms[5], terms[6]

    def forward_kinematics(self, lengths: Vec, seed: Vec, tol: float, max_iter: int
                           ) -> tuple[Vec, list[Vec]]:
        """Newton-Raphson for the pose with these rod lengths, from ``seed``.

        Returns:
            The pose and the rod Jacobian rows there.

        Raises:
            ArithmeticError: singular Jacobian, divergence or no convergence (with why).
        """
        a, b, z = seed
        l1, l2, l3 = lengths
        for _ in range(max_iter):
            cur, rows, _ = self.rod_lengths(a, b, z)
            r1, r2, r3 = cur[0] - l1, cur[1] - l2, cur[2] - l3
            if max(abs(r1), abs(r2), abs(r3)) < tol:
                return (a, b, z), rows
            dx = solve3(rows, r1, r2, r3)
            if dx is None:
                raise ArithmeticError(f'singular rod Jacobian near pose {(a, b, z)}')
            a, b, z = a - dx[0], b - dx[1], z - dx[2]
            if not (abs(a) < 1.5 and abs(b) < 1.5 and abs(z) < 100.0):
                raise ArithmeticError('iteration diverged')
        raise ArithmeticError(f'no convergence in {max_iter} iterations')

    def tip(self, a: float, b: float, z: float) -> Vec:
        """Tool tip position in base_link [m]."""
        r = z + self.ld
        sa, ca, sb, cb = sin(a), cos(a), sin(b), cos(b)
        return (-r * sb, r * sa * cb, -r * ca * cb)

    def tip_motion(self, a: float, b: float, z: float, da: float, db: float, dz: float
                   ) -> tuple[Vec, tuple[Vec, Vec, Vec], Vec]:
        """Tip position [m], Jacobian columns d tip/d(alpha, beta, zp), bias Jdot xdot [m/s^2]."""
        r = z + self.ld
        sa, ca, sb, cb = sin(a), cos(a), sin(b), cos(b)
        n = (sb, -sa * cb, ca * cb)
        n_a = (0.0, -ca * cb, -sa * cb)
        n_b = (cb, sa * sb, -ca * sb)
        da2, dab, db2 = da * da, da * db, db * db
        n2 = (-sb * db2,
              sa * cb * da2 + 2.0 * ca * sb * dab + sa * cb * db2,
              -ca * cb * da2 + 2.0 * sa * sb * dab - ca * cb * db2)
        n1 = (cb * db, -ca * cb * da + sa * sb * db, -sa * cb * da - ca * sb * db)
        pos = (-r * n[0], -r * n[1], -r * n[2])
        cols = ((-r * n_a[0], -r * n_a[1], -r * n_a[2]),
                (-r * n_b[0], -r * n_b[1], -r * n_b[2]),
                (-n[0], -n[1], -n[2]))
        bias = tuple(-r * n2[k] - 2.0 * dz * n1[k] for k in range(3))
        return pos, cols, bias  # type: ignore[return-value]

    # -- dynamics ---------------------------------------------------------------------------

    def terms(self, a: float, b: float, z: float, da: float, db: float, dz: float,
              ) -> Terms:
        """Pose-space dynamics terms at (x, xdot).

        Returns:
            (M as (m11, m12, m13, m22, m23, m33) [kg m^2, kg m, kg], c = V(x, xdot) xdot,
            G, rod lengths [m], rod Jacobian rows, rod rates [m/s], rod bias accelerations
            Jdot_L xdot [m/s^2]), with M xddot + c + G equal to the generalized forces.
        """
        return self.trig_terms(sin(a), cos(a), sin(b), cos(b), z, da, db, dz)

    def trig_terms(self, sa: float, ca: float, sb: float, cb: float, z: float, da: float,
               db: float, dz: float, moment: list[float] | None = None) -> Terms:
        """M, c, G and the rods' lengths, Jacobian rows, rates and bias accelerations.

        Not split: M, c, G and the moment share each rod's scalars in one hot loop (docs/model.md).

        Args:
            moment: a list to fill with the rods' share of the head's first moment for the
                5-DOF machine (``GantryDynamics.head_moment_values``): [p_x, p_y, dp_x/dx
                (3), dp_y/dx (3), bias x, bias y] [kg m, kg m/s^2], from the same per-rod
                values (None: not computed).
        """
        # The hot path, written out in scalars for speed (docs/model.md derives each line).
        g, m2, c2, kc, m1c1 = self.g, self.m2, self.c2, self.kc, self.m1c1
        # Bodies on the axis (closed form, docs/model.md section "Bodies on the axis").
        big_a = self.a0 + (self.a1 + self.a2 * z) * z
        big_b = self.bk0 + self.bk1 * z
        big_d = self.d0 + self.d1 * z
        cb2, sbcb = cb * cb, sb * cb
        da2, dab, db2 = da * da, da * db, db * db
        maa_b = 2.0 * (self.iz - self.ix) * sbcb
        m11 = big_a * cb2 + self.ix * cb2 + self.iz * sb * sb
        m12 = m13 = m23 = 0.0
        m22 = big_a + self.iy
        m33 = self.ck
        c1_ = 2.0 * big_b * cb2 * da * dz - 2.0 * big_a * sbcb * dab + maa_b * dab
        c2_ = 2.0 * big_b * db * dz + big_a * sbcb * da2 - 0.5 * maa_b * da2
        c3_ = -big_b * (cb2 * da2 + db2)
        g1 = g * big_d * sa * cb
        g2 = g * big_d * ca * sb
        g3 = -g * self.dk * ca * cb
        # Shared by the three rods: w_z = -n, and the bias terms of e1 = R ex, n, ndot.
        sasb, sacb, casb, cacb = sa * sb, sa * cb, ca * sb, ca * cb
        wzx, wzy, wzz = -sb, sacb, -cacb
        e1x, e1y, e1z, nb_x, nb_y, nb_z, e2y, e2z = frame_bias(sa, ca, sb, cb, z, da, db, dz)
        m2c2 = m2 * c2
        lengths: list[float] = []
        rows: list[Vec] = []
        rates: list[float] = []
        bias: list[float] = []
        zsb, zcb, zsacb, zcacb = z * sb, z * cb, z * sacb, z * cacb
        zsasb, zcasb = z * sasb, z * casb
        mx = my = jx0 = jx1 = jx2 = jy0 = jy1 = jy2 = hx = hy = 0.0
        for bx, by, px, py in self.joints:
            wy = px * sasb + py * ca + zsacb
            wz = py * sa - px * casb - zcacb
            dx, dy = px * cb - zsb - bx, wy - by
            way, waz = -wz, wy
            wbx = -px * sb - zcb
            wby = px * sacb - zsasb
            wbz = zcasb - px * cacb
            ln = sqrt(dx * dx + dy * dy + wz * wz)
            inv = 1.0 / ln
            inv2 = inv * inv
            ux, uy, uz = dx * inv, dy * inv, wz * inv
            ja = uy * way + uz * waz
            jb = ux * wbx + uy * wby + uz * wbz
            jz = ux * wzx + uy * wzy + uz * wzz
            vx = wbx * db + wzx * dz
            vy = way * da + wby * db + wzy * dz
            vz = waz * da + wbz * db + wzz * dz
            rate = ja * da + jb * db + jz * dz
            lc = ln - c2
            kk = kc + m2 * lc * lc
            kiso = kk * inv2
            dm = m2 - kiso
            # M += kiso J^T J + (m2 - kiso) jL jL^T
            dja, djb = dm * ja, dm * jb
            m11 += kiso * (way * way + waz * waz) + dja * ja
            m12 += kiso * (way * wby + waz * wbz) + dja * jb
            m13 += kiso * (way * wzy + waz * wzz) + dja * jz
            m22 += kiso * (wbx * wbx + wby * wby + wbz * wbz) + djb * jb
            m23 += kiso * (wbx * wzx + wby * wzy + wbz * wzz) + djb * jz
            m33 += kiso + dm * jz * jz  # |w_z| = |n| = 1
            # c += J^T (W a0 + h) = J^T (kiso a0 + coefh v) + radial jL, a0 the bias acceleration
            acx = px * e1x + nb_x
            acy = px * e1y + py * e2y + nb_y
            acz = px * e1z + py * e2z + nb_z
            coefh = (2.0 * m2 * lc - 2.0 * kk * inv) * rate * inv2
            ua0 = ux * acx + uy * acy + uz * acz
            vperp2 = vx * vx + vy * vy + vz * vz - rate * rate
            radial = dm * ua0 + m2c2 * vperp2 * inv2 - coefh * rate
            qx = kiso * acx + coefh * vx
            qy = kiso * acy + coefh * vy
            qz = kiso * acz + coefh * vz
            c1_ += way * qy + waz * qz + radial * ja
            c2_ += wbx * qx + wby * qy + wbz * qz + radial * jb
            c3_ += wzx * qx + wzy * qy + wzz * qz + radial * jz
            # G += m2 g uz jL + (S g / L)(Jz - uz jL), S = m1 c1 + m2 (L - c2)
            sgl = (m1c1 + m2 * lc) * g * inv
            kj = (m2 * g - sgl) * uz
            g1 += kj * ja + sgl * waz
            g2 += kj * jb + sgl * wbz
            g3 += kj * jz + sgl * wzz
            lengths.append(ln)
            rows.append((ja, jb, jz))
            rates.append(rate)
            lb = ua0 + vperp2 * inv  # L'' at x'' = 0
            bias.append(lb)
            if moment is not None:
                # the rod's first moment m_rod B_i + S u, S = m1 c1 + m2 (L - c2) (the
                # axis bodies and m_rod B_i are GantryDynamics'); d(S u)/dx_j = m2 L_j u
                # + (S / L)(w_j - L_j u); its bias m2 L'' u + 2 m2 L' u' + S u''
                s = m1c1 + m2 * lc
                sl = s * inv
                kq = m2 - sl
                mx += s * ux
                my += s * uy
                jx0 += kq * ja * ux
                jx1 += kq * jb * ux + sl * wbx
                jx2 += kq * jz * ux + sl * wzx
                jy0 += kq * ja * uy + sl * way
                jy1 += kq * jb * uy + sl * wby
                jy2 += kq * jz * uy + sl * wzy
                tw = 2.0 * rate * kq
                hx += kq * lb * ux + tw * (vx - rate * ux) * inv + sl * acx
                hy += kq * lb * uy + tw * (vy - rate * uy) * inv + sl * acy
        if moment is not None:
            moment[:] = [mx, my, jx0, jx1, jx2, jy0, jy1, jy2, hx, hy]
        return ((m11, m12, m13, m22, m23, m33), (c1_, c2_, c3_), (g1, g2, g3), lengths, rows,
                rates, bias)

    def potential_energy(self, a: float, b: float, z: float) -> float:
        """Gravitational potential energy, zero at the height of the static platform [J]."""
        g = self.g
        energy = -g * (self.d0 + self.d1 * z) * cos(a) * cos(b)
        lengths, _, uzs = self.rod_lengths(a, b, z)
        for ln, uz in zip(lengths, uzs, strict=True):
            energy += g * uz * (self.m1c1 + self.m2 * (ln - self.c2))
        return energy

    def stop_forces(self, lengths: list[float], rates: list[float]) -> list[float]:
        """End-stop forces along each rod: a one-sided spring-damper beyond the stroke [N]."""
        out = []
        for ln, rate in zip(lengths, rates, strict=True):
            if ln < self.lmin:
                f = self.kstop * (self.lmin - ln) - self.cstop * rate
                out.append(f if f > 0.0 else 0.0)
            elif ln > self.lmax:
                f = self.kstop * (self.lmax - ln) - self.cstop * rate
                out.append(f if f < 0.0 else 0.0)
            else:
                out.append(0.0)
        return out

    def accel(self, x: Vec, v: Vec, forces: Vec, tip_force: Vec, stops: bool = True) -> Vec:
        """Forward dynamics: pose accelerations [rad/s^2, rad/s^2, m/s^2].

        Args:
            x, v: pose and pose rate.
            forces: rod forces along each rod, positive extending it [N].
            tip_force: external force on the tool tip in base_link [N].
            stops: add the end-stop forces beyond the stroke.
        """
        a, b, z = x
        sa, ca, sb, cb = sin(a), cos(a), sin(b), cos(b)
        terms = self.trig_terms(sa, ca, sb, cb, z, v[0], v[1], v[2])
        q1, q2, q3 = self.pose_forces(sa, ca, sb, cb, z, terms, forces, tip_force, stops)
        return solve_spd3(terms[0], q1, q2, q3)

    def pose_forces(self, sa: float, ca: float, sb: float, cb: float, z: float, terms: Terms,
                    forces: Vec, tip_force: Vec, stops: bool) -> Vec:
        """The pose-space right-hand side J_L^T (F + F_stop) + J_tip^T f - c - G.

        Args:
            sa, ca, sb, cb, z: sin and cos of the tilts, and zp, of the pose.
            terms: :meth:`_terms` at the pose and its rate.
            forces: rod forces [N]; tip_force: force on the tool tip [N];
            stops: add the end-stop forces beyond the stroke.
        """
        _, c, gv, lengths, rows, rates, _ = terms
        f1, f2, f3 = forces
        if stops and (min(lengths) < self.lmin or max(lengths) > self.lmax):
            s1, s2, s3 = self.stop_forces(lengths, rates)
            f1, f2, f3 = f1 + s1, f2 + s2, f3 + s3
        r0, r1, r2 = rows
        # Tip force: J_tip^T f = (-(z + Ld) n_a . f, -(z + Ld) n_b . f, -n . f).
        fx, fy, fz = tip_force
        r = z + self.ld
        q1 = r0[0] * f1 + r1[0] * f2 + r2[0] * f3 - c[0] - gv[0] + r * (ca * cb * fy + sa * cb * fz)
        q2 = r0[1] * f1 + r1[1] * f2 + r2[1] * f3 - c[1] - gv[1] \
            - r * (cb * fx + sa * sb * fy - ca * sb * fz)
        q3 = r0[2] * f1 + r1[2] * f2 + r2[2] * f3 - c[2] - gv[2] \
            - (sb * fx - sa * cb * fy + ca * cb * fz)
        return (q1, q2, q3)


def frame_bias(sa: float, ca: float, sb: float, cb: float, z: float, da: float, db: float,
               dz: float) -> tuple[float, float, float, float, float, float, float, float]:
    """The joint points' bias accelerations (at zero pose acceleration) shared by the rods:
    those of e1 = R ex (x, y, z), of -zp n (x, y, z) and of e2 = R ey (y, z), for the pose
    (sines and cosines of alpha, beta; zp [m]) and its rates; the kernel's and the gantry
    model's one source of them."""
    da2, dab, db2 = da * da, da * db, db * db
    sasb, sacb, casb, cacb = sa * sb, sa * cb, ca * sb, ca * cb
    e1x = -cb * db2
    e1y = -sasb * (da2 + db2) + 2.0 * cacb * dab
    e1z = casb * (da2 + db2) + 2.0 * sacb * dab
    nb_x = -z * (-sb * db2) - 2.0 * dz * (cb * db)
    nb_y = -z * (sacb * (da2 + db2) + 2.0 * casb * dab) - 2.0 * dz * (sasb * db - cacb * da)
    nb_z = z * (cacb * (da2 + db2) - 2.0 * sasb * dab) + 2.0 * dz * (sacb * da + casb * db)
    return e1x, e1y, e1z, nb_x, nb_y, nb_z, -ca * da2, -sa * da2


def solve_spd3(m: tuple[float, ...], q1: float, q2: float, q3: float) -> Vec:
    """Solve M y = q for a symmetric positive definite 3x3 M given as its upper triangle.

    Raises:
        ValueError: M is not positive definite.
    """
    m11, m12, m13, m22, m23, m33 = m
    if m11 <= 0.0:
        raise ValueError('mass matrix is not positive definite')
    l11 = sqrt(m11)
    l21, l31 = m12 / l11, m13 / l11
    t22 = m22 - l21 * l21
    if t22 <= 0.0:
        raise ValueError('mass matrix is not positive definite')
    l22 = sqrt(t22)
    l32 = (m23 - l31 * l21) / l22
    t33 = m33 - l31 * l31 - l32 * l32
    if t33 <= 0.0:
        raise ValueError('mass matrix is not positive definite')
    l33 = sqrt(t33)
    y1 = q1 / l11
    y2 = (q2 - l21 * y1) / l22
    y3 = (q3 - l31 * y1 - l32 * y2) / l33
    x3 = y3 / l33
    x2 = (y2 - l32 * x3) / l22
    x1 = (y1 - l21 * x2 - l31 * x3) / l11
    return (x1, x2, x3)


def solve3(rows: list[Vec], q1: float, q2: float, q3: float,
           min_ratio: float = 1.0e-9) -> Vec | None:
    """Solve A y = q, A given by its rows, by Cramer's rule; None when A is near singular.

    Near singular: |det A| below ``min_ratio`` times the product of the row norms
    (Hadamard's bound), a scale-free test.
    """
    (a11, a12, a13), (a21, a22, a23), (a31, a32, a33) = rows
    c11 = a22 * a33 - a23 * a32
    c12 = a23 * a31 - a21 * a33
    c13 = a21 * a32 - a22 * a31
    det = a11 * c11 + a12 * c12 + a13 * c13
    bound = sqrt((a11 * a11 + a12 * a12 + a13 * a13) * (a21 * a21 + a22 * a22 + a23 * a23)
                 * (a31 * a31 + a32 * a32 + a33 * a33))
    if not abs(det) > min_ratio * bound:
        return None
    inv = 1.0 / det
    y1 = (q1 * c11 + q2 * (a13 * a32 - a12 * a33) + q3 * (a12 * a23 - a13 * a22)) * inv
    y2 = (q1 * c12 + q2 * (a11 * a33 - a13 * a31) + q3 * (a13 * a21 - a11 * a23)) * inv
    y3 = (q1 * c13 + q2 * (a12 * a31 - a11 * a32) + q3 * (a11 * a22 - a12 * a21)) * inv
    return (y1, y2, y3)


def saturate(forces: Vec, limit_n: float | None) -> Vec:
    """Clip each rod force to [-limit_n, limit_n] [N]; None leaves them as they are.

    Raises:
        ValueError: a force is NaN (a NaN compares false both ways and would pass a clip).
    """
    f1, f2, f3 = forces
    if f1 != f1 or f2 != f2 or f3 != f3:
        raise ValueError(f'rod forces must not be NaN, got {list(forces)}')
    if limit_n is None:
        return forces
    return (min(max(f1, -limit_n), limit_n), min(max(f2, -limit_n), limit_n),
            min(max(f3, -limit_n), limit_n))
