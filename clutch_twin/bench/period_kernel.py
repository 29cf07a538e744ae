"""The compiled period loop (numba; imported only with ``CLUTCH_TWIN_JIT=1``): see :mod:`.compiled`.

One kernel for every bench the loop covers, compiled once and cached on disk: the
driveline mode's stepper and outputs (its sampler, then the truth joints) come in as
first-class functions (numba ``cfunc`` pointers, :func:`.compiled._module_text`), the bench's
shape as the integer layout ``I``.  Integer layout ``I``: 0 nodes, 1 elements,
2 inputs, 3 valve packs, 4 substeps, 5 controller every, 6 fast sensors every,
7 IR every, 8 brake bound, 9 motor node, 10 brake node, 11 inertias, 12 joints,
13 valve pressure slot, 14 hold release clamp (-1), 15/16 the shafts' truth
columns, 17.. each valve pack's thermal index, then the sensors' read-count slot.  Floats ``F``: 0 h, 1 period,
2 driveline t0, 3 step count k, 4 t, 5 motor torque, 6 brake torque, 7 holding
(1/0), 8 over-power time, 9 its trip time, 10 brake slip-power rating,
11 interlock temperature, 12 interlock speed.  Watch ``WQ``: see
:meth:`.compiled.BenchKernel._pack_watch`.  Returns ``(periods run, why)``; why:
0 ran ``nmax``, 1 a watch test failed, 2 a driveline event, 3 another reason
(a non-finite input, the hold's release, a rejected friction power),
4 an interlock, 5 a noise block used up.
"""
import math

import numba
import numpy as np

from clutch_twin.physics.device_kernels import (brake_step, motor_step, sensor_can_read, sensor_read,
                                                sensor_update, thermal_step, valve_step)


@numba.njit(cache=True, nogil=True)
def chunk(advance, outputs, nmax, n0, I, F, S, VS, VP, MS, MP, BS, BP, TS, TP, TT, SS, SP,
          NZ, NZLEN, R, CMD, WQ, MSL, BSL, CL, LP, HN, HW, WP, FP, NFN, OT, OJ, OP, OTT, OR, OFP, C):
    """Run up to ``nmax`` quiet periods from period ``n0`` (see the module doc)."""
    n_nodes = I[0]; nf = I[1]; ni = I[2]; nv = I[3]; substeps = I[4]
    ctl_every = I[5]; fast_every = I[6]; ir_every = I[7]; has_brake = I[8] != 0
    motor_node = I[9]; brake_node = I[10]; inertias = I[11]; nj = I[12]; vp = I[13]
    release = I[14]
    read_count = I[17 + nv]
    h = F[0]; period = F[1]; T0 = F[2]
    ns = SS.shape[0]
    base_u = 2 * n_nodes + nf
    FV = np.zeros(nv)
    SB = S.copy(); VSB = VS.copy(); MSB = MS.copy(); BSB = BS.copy(); TSB = TS.copy()
    TTB = TT.copy(); SSB = SS.copy(); RB = R.copy(); FB = F.copy(); WPB = WP.copy()
    FPB = FP.copy(); NFB = NFN.copy()
    A = np.zeros(n_nodes); TAU = np.zeros(nf); SCR = np.zeros(2 * n_nodes + nf)
    POS = np.zeros(nj); VEL = np.zeros(nj); EFF = np.zeros(nj)
    for i in range(nmax):
        n = n0 + i
        # -- controller tick: ProgramExecutor.quiet, the same expressions
        if n % ctl_every == 0 and n != 0:
            t = F[4]
            if t >= WQ[0] - 1e-9 or t >= WQ[1] - 1e-9:
                return i, 1
            if WQ[2] > 0.0:
                q = WQ[3]
                j = int(WQ[4])
                if q == 0.0:
                    x = abs(R[0] - WQ[5] * R[1])
                elif q == 1.0:
                    x = abs(R[j])
                else:
                    x = R[j] if j >= 0 else math.nan
                holds = x > WQ[6] if WQ[7] > 0.0 else x < WQ[6]
                if holds != (WQ[8] > 0.0) or (holds and t - WQ[9] >= WQ[10] - 1e-9):
                    return i, 1
            if WQ[11] == WQ[11]:
                for j in range(nv):
                    if R[4 + nv + j] > WQ[11]:
                        return i, 1
            for j in range(int(WQ[14])):
                ratio = WQ[15 + 2 * j]
                since = WQ[16 + 2 * j]
                slipping = abs(R[0] - ratio * R[1]) > WQ[12]
                if slipping != (since == since) or (slipping and t - since > WQ[13] + 1e-9):
                    return i, 1
        # -- the reads due after this period need noise
        m = n + 1
        fast = m % fast_every == 0
        ir = m % ir_every == 0
        for j in range(ns):
            due = fast if j < 4 + nv else ir
            if due and not sensor_can_read(SS[j], NZ[j, :NZLEN[j]]):
                return i, 5
        # -- keep the period's start (rolled back if the period needs Python)
        SB[:] = S; VSB[:] = VS; MSB[:] = MS; BSB[:] = BS; TSB[:] = TS; TTB[:] = TT
        SSB[:] = SS; RB[:] = R; FB[:] = F; WPB[:] = WP; FPB[:] = FP; NFB[:] = NFN
        # -- BenchDevices.step: valves -> motor -> brake -> plant -> truth -> sensors
        for j in range(nv):
            FV[j] = valve_step(VS[j], VP[j], CMD[j])
        w_in = S[n_nodes + motor_node] if motor_node >= 0 else 0.0
        w_out = S[n_nodes + brake_node] if (has_brake and brake_node >= 0) else 0.0
        tm = motor_step(MS, MP, w_in, CMD[nv], CMD[nv + 1] > 0.0, CMD[nv + 2], CMD[nv + 3] > 0.0)
        tb_raw = brake_step(BS, BP, CMD[nv + 4], w_out) if has_brake else 0.0
        # Drivetrain.step
        F[5] = tm
        tb = tb_raw if tb_raw > 0.0 else 0.0
        F[6] = tb
        for s in MSL:
            S[base_u + s] = tm
        for s in BSL:
            S[base_u + s] = tb
        for j in range(CL.shape[0]):
            v = CL[j, 1]
            fn = FV[v] if v >= 0 else 0.0
            fn = fn if fn > 0.0 else 0.0
            NFN[j] = fn
            S[base_u + CL[j, 0]] = fn
        stop = 0
        for s in range(ni):
            if not (-math.inf < S[base_u + s] < math.inf):
                stop = 3
        if F[7] > 0.0 and release >= 0 and NFN[release] > 0.0:
            stop = 3                     # the output hold ends: Python clears it
        if stop == 0:
            t0 = T0 + F[3] * h
            done, ev = advance(t0, h, substeps, True, True, S, SCR, C)
            if ev != 0:
                stop = 2
            else:
                F[3] += done
                F[4] = T0 + F[3] * h
                if F[7] > 0.0:
                    for j in range(HN.shape[0]):
                        S[n_nodes + HN[j]] = HW[j]
                for j in range(LP.shape[0]):
                    wk = S[2 * n_nodes + LP[j, 0]]
                    p = (wk - WP[j]) / period
                    WP[j] = wk
                    FP[j] = p
                    th = LP[j, 1]
                    if th >= 0:
                        temp = thermal_step(TS[th], TP[th], p)
                        if temp != temp:
                            stop = 3
                        TT[th] = temp
        if stop == 0:
            # Drivetrain.truth
            outputs(F[4], S, A, TAU, POS, VEL, EFF, C)
            # BenchDevices._update_sensors
            sensor_update(SS[0], SP[0], VEL[I[15]])
            sensor_update(SS[1], SP[1], VEL[I[16]])
            sensor_update(SS[2], SP[2], EFF[I[15]])
            sensor_update(SS[3], SP[3], EFF[I[16]])
            for j in range(nv):
                sensor_update(SS[4 + j], SP[4 + j], VS[j, vp])
                sensor_update(SS[4 + nv + j], SP[4 + nv + j], TT[I[17 + j]])
            # the runner: interlocks (plant_interlock, OverpowerMonitor.update)
            hot = False
            for j in range(TT.shape[0]):
                if TT[j] > F[11]:
                    hot = True
            for j in range(inertias):
                if abs(VEL[j]) > F[12]:
                    hot = True
            exceeded = has_brake and tb_raw * abs(w_out) > F[10]
            F[8] = F[8] + period if exceeded else 0.0
            if hot or F[8] > F[9]:
                stop = 4
        if stop == 0:
            # -- reads (BenchDevices.read_fast / read_temperatures); a reading Python refuses
            # (NaN on a quantized channel: the count stays) goes to Python
            for j in range(ns):
                if (fast if j < 4 + nv else ir):
                    count = SS[j, read_count]
                    x = sensor_read(SS[j], SP[j], NZ[j, :NZLEN[j]])
                    if x != x and SS[j, read_count] == count:
                        stop = 3
                    R[j] = x
        if stop != 0:
            S[:] = SB; VS[:] = VSB; MS[:] = MSB; BS[:] = BSB; TS[:] = TSB; TT[:] = TTB
            SS[:] = SSB; R[:] = RB; F[:] = FB; WP[:] = WPB; FP[:] = FPB; NFN[:] = NFB
            return i, stop
        # -- what the runner records and sums up
        OT[i] = F[4]
        for j in range(nj):
            OJ[i, j] = POS[j]
            OJ[i, nj + j] = VEL[j]
            OJ[i, 2 * nj + j] = EFF[j]
        for j in range(nv):
            OP[i, j] = VS[j, vp]
        for j in range(TT.shape[0]):
            OTT[i, j] = TT[j]
        for j in range(ns):
            OR[i, j] = R[j]
        for j in range(FP.shape[0]):
            OFP[i, j] = FP[j]
    return nmax, 0
