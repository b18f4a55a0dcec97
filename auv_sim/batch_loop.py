"""The batched engine's compiled loop: doc/explanation/design.md's step, one stage function a stage.

:func:`simulate` runs every run of a call, and every step k = 0..N of a run, as the stages
of "Discrete-time semantics" in doc/explanation/design.md, in that order:

1. :func:`measure`: every vehicle's odometry, every follower's sonar of the leader
   (with noisy sensors :func:`draw_sensors` first draws the step's numbers);
2. :func:`broadcast` (formations): the leader's communication trigger (124)-(126);
   then the leader-velocity link delivers to the followers: :func:`ideal_link` (one
   step late) or :func:`acoustic_link` (the half-duplex modem of
   :mod:`auv_sim.sea.channel.kernels`);
3. :func:`guide` (formations): each follower's slot, LOS (or integral-LOS) heading and
   virtual structure, or its slot reference;
4. :func:`control`: every vehicle's controller and its actuator trigger (97);
   then :func:`record`: the summary's statistics of the step (the engine's RunRecord,
   folded as it goes);
5. :func:`integrate` (k < N): one RK4 step of every plant holding sat(tau_hat_k) (a
   gauss_markov current steps first, :func:`gauss_markov`), then :func:`diverged`, the
   first vehicle whose state is no longer finite.

:func:`finish` writes what the summary reads at the end of a run (final states, the link's
counters). Every equation is a shared kernel's, the one the scalar engine, the ROS
nodes or the scalar summary call: :func:`auv_sim.measurement.measure`, :func:`auv_sim.sea.sensors.perturb`,
:func:`auv_control.kernels.control_step` and the trigger rules,
:func:`auv_formation.kernels.slot_and_los`, ``ilos_heading`` and ``virtual_structure``,
:func:`auv_sim.model.rk4_plant_step` (``_with_current``), the link's ``link_offer``,
``link_advance``, ``link_resolve``; the summary's chattering and slot demand
(:mod:`auv_sim.results.kernels`). A stage only moves numbers between the run's arrays
and those kernels; the one equation written here is the true slot of :func:`record`
(``auv_sim.results.record.slot_from_pose`` is vectorised numpy, no scalar kernel).

Every function here is a plain Python function registered with numba
(``register_jitable``, ``inline='always'``): :func:`auv_sim.batch.compile_batch` compiles
:func:`simulate` with every stage inlined in numba's IR and then copy-propagated
(``auv_sim.batch._pipeline``), so that a stage's arrays are the loop's own variables.
Why: numba counts the references to an array atomically whenever a variable takes it;
a stage called with its ~10 arrays at every step made the loop twice as slow as the one
function it replaces. Two rules keep the step free of such counts: take the arrays out of
a tuple once per run, not at every step (``link_st`` in :func:`simulate`), and make no
array view in the step (``o_f[r]``: once per run; ``_event`` takes the row index).

The layout of the parameter rows (``I_*``, ``F_*``) and of the float outputs (``O_*``)
is the contract with :mod:`auv_sim.batch`, which packs and reads them.

Size: over 600 lines, of which about 210 are docstrings (the stages and the table of the
run's arrays with their shapes and units below) and 400 code; the stages stay in the
module of the one loop they are inlined into, so that what the compiled step does reads in
one file.

Arrays of a run (V = vehicles of the call, the first ``nv`` used; index 0 the leader):

========  ========  ======================================================================
name      shape     content (at step k, while the step runs)
========  ========  ======================================================================
x         (V, 6)    true state (x m, y m, psi rad unwrapped, u m/s, v m/s, r rad/s)
y         (V, 6)    measured state (odometry: noise, psi round-tripped)
son       (V, 3)    follower i's sonar of the leader (x m, y m, psi rad), as guidance reads
son_raw   (V, 3)    its last sample before the round trip (a lost sample holds it)
ref       (V, 9)    reference (x_d, y_d, psi_d, u_d, v_d, r_d, udot_d, vdot_d, rdot_d)
cs        (V, 12)   controller state: (delta, deltadot, h, g, gdot), r_d of the cached
                    h factor (nan: none yet), that factor, u_d of the cached transition
                    of (59) (nan: none yet), that transition (4)
cmd       (V, 5)    continuous command (tau1 m/s^2, tau2 rad/s^2), errors (49) (m, m, rad)
held      (V, 2)    held command tau_hat (unsaturated)
v_fd      (V,)      follower's desired sway state (122) (m/s)
y_int     (V,)      follower's integral-LOS state (s; guidance ilos, else 0)
hv        (V, 3)    leader velocity (u, v, r) the follower holds (last delivered)
h_sample  (V,)      sample step of it (-1: none)
eta       (V, 2)    the dynamic actuator trigger's eta per channel at t_k (kind dynamic)
obs       (V, 15)   current observer (current_compensation): (u, v, c_x, c_y), the 10 of
                    its covariance (auv_control.kernels), the water reference's v_w (m/s)
w         (V, 10)   noisy sensors' draws of the step (6 odometry normals; sonar: 3, uniform)
========  ========  ======================================================================

Scalar state of a run, tuples: ``bc`` the broadcaster's held (last broadcast) velocity
(u, v, r); ``ceta`` the dynamic link trigger's eta per channel (u, v, r); ``wire`` the
ideal link's velocity in flight and whether one is; ``gm`` the gauss_markov current's
deviations (speed m/s, direction rad) and its (V_c, beta_c).

Event outputs (``o_ev[r, 2 i + j]``, ``o_com[r]``) are (count, last step, min gap, max
gap): their ``last`` (-1: none) is also what the triggers read as the channel's last
event.
"""
from __future__ import annotations

import math

import numpy as np
from numba.extending import register_jitable

from auv_control import estimator_kernels as est_kernels
from auv_control import kernels as ctrl_kernels
from auv_formation import kernels as guid_kernels
from auv_sim import measurement, model
from auv_sim.results import kernels as res_kernels
from auv_sim.sea import current, sensors
from auv_sim.sea.channel import encoding as ch_encoding
from auv_sim.sea.channel import kernels as lk

#: Trigger kinds as the loop sees them (``ints[r, I_AK]``, ``ints[r, I_CK]``).
ACT_KINDS = {'continuous': 0, 'relative': 1, 'periodic': 2, 'dynamic': 3}
COM_KINDS = {'continuous': 0, 'joint': 1, 'periodic': 2, 'dynamic': 3}
GUIDE_KINDS = {'los': 0, 'slot': 1, 'ilos': 2}
SIGNALS = {'measured': 0, 'reference': 1}
#: ``current_compensation.vehicles`` (``ints[r, I_COMP]``; 0: kind none)
COMP_VEHICLES = {'leader': 1, 'followers': 2, 'all': 3}

# layout of a run's integer parameter row
I_N, I_NV, I_AK, I_AMIN, I_CK, I_CMIN, I_REF = range(7)
I_CUR = 7           # current: 0 none, 1 constant (F_VC, F_BC), 2 gauss_markov (F_GM)
I_NOISE = 8         # sensor noise: 0 off, 1 on
I_CROW, I_NROW = 9, 10      # where the run's current / sensor generators are in gens
I_CH = 11           # leader-velocity link: 0 ideal, 1 acoustic
I_LCAP = 12         # frames the acoustic link can send in the run (bound)
I_AROW = 13         # the run's row of the loss draws' and the deliveries' tables
I_GUIDE = 14        # formation.guidance: GUIDE_KINDS
I_CSIG = 15         # communication_trigger.signal: SIGNALS
I_COMP = 16         # current_compensation: COMP_VEHICLES (0: none)
I_NAV = 17          # navigation_filter: 0 none, 1 ekf
I_STATION = 18      # 1: the formation stops at the leader's goal (Scenario.formation_goal)
I_HIST = 19         # steps the leader trackers keep for the broadcast's age (0: none)
NI = 20
# layout of a run's float parameter row
(F_DT, F_A, F_B, F_C, F_D, F_KAPPA, F_T1M, F_T2M, F_KH, F_PDT) = range(10)
F_AC = 10           # actuator trigger (97): C0, C1, D0, D1
F_CA = 14           # communication trigger (124): A0, A1, A2, B0, B1, B2
F_CONSTS = 20       # the 20 constants of control_step
F_VC, F_BC = 40, 41     # constant current (V_c m/s, beta_c rad)
F_ODO = 42          # odometry sigmas (x, y, psi, u, v, r)
F_SON = 48          # sonar sigmas (x, y, psi), then the dropout probability
F_LC = 52           # the link's constants (lk.link_constants)
F_ENC = 62          # u, v, r field bounds (min, max, resolution each)
F_GM = 71           # gauss_markov: speed, direction, their stds, a and q of both
F_APER, F_CPER = 79, 80     # periodic triggers' periods in steps (fractional allowed)
F_WG = 81           # omega_g of (59), rad/s
F_ADYN = 82         # dynamic actuator trigger: theta, a, b (dynamic_constants), eta0
F_CDYN = 86         # dynamic communication trigger: the same
F_OBS = 90          # current observer: a, b, c, tau1_max, R, q_nu, q_c, min_speed, dt,
                    # initial_std (auv_control.current_observer.CurrentObserver)
F_NAV = 100         # navigation filter: odometry variances (6), q_u, q_v, q_r, q_c,
                    # initial_std, the controller's a, b, c, d, kappa, the tracker's
                    # sonar variances (3), q_xy, q_psi, q_b (auv_control.navigation;
                    # initial_std is also the tracked drift's initial sigma)
NF = 122
# per run and vehicle float outputs
(O_MT1, O_MT2, O_MC1, O_MC2, O_EX, O_EY, O_EP, O_XD, O_YD, O_LSUM, O_LMAX) = range(11)
O_X = 11            # final state, 6
O_SX, O_SY = 17, 18     # a follower's slot (112) at step N: behind the leader's true pose
# chattering over the settled steps (auv_sim.results.health): the previous settled step's
# (tau1, tau2) and (tau_hat1, tau_hat2), sign changes of tau1, tau2, total variation of
# tau_hat1, tau_hat2
O_PC, O_PH, O_SC, O_TV = 19, 21, 23, 25
# a follower's slot demand: steps over the reachable values, max squared speed, max |r_l|
O_DN, O_DS2, O_DR = 27, 28, 29
NO = 30
# a follower's guidance constants (guid[r, i]): L_x, L_y (m), k_D1, k_D2 (m), L2 (m^2), b,
# c, dt (s) (FollowerGuidance's), sigma (m/s, integral LOS)
NG = 9


def _stage(fn):
    # inlined (see the module docstring); error_model='numpy' as the loop always had
    return register_jitable(error_model='numpy', inline='always')(fn)


# ------------------------------------------------------------------------------ the loop

def simulate(ints, flts, x0, guid, refs, gens, fmap, u_tab, settle, keep,
             o_ev, o_com, o_sat, o_f, o_late, o_div, ev_flags, bc_flags,
             o_dl, o_ndl, o_link, o_lcnt, o_lfl, o_busy):
    """Every run r of a call, steps k = 0..N_r, stage by stage.

    Parameters
    ----------
    ints : ndarray of int64, shape (R, NI)
        Integer parameters of each run (layout ``I_*``).
    flts : ndarray of float64, shape (R, NF)
        Float parameters of each run (layout ``F_*``), taken from the scalar objects.
    x0 : ndarray, shape (R, V, 6)
        Initial states.
    guid : ndarray, shape (R, V, NG)
        Follower i's guidance constants (L_x m, L_y m, k_D1 m, k_D2 m, L2 m^2, b, c,
        dt s, sigma m/s) (layout ``NG``).
    refs : ndarray, shape (n_ref, N + 1, 9)
        The leader's reference of every step (row ``ints[r, I_REF]``).
    gens : numba.typed.List of numpy.random.Generator
        The scalar engine's own generators, drawn in their streams' documented order:
        ``gens[ints[r, I_CROW]]`` the gauss_markov current's (two standard normals a
        step, :meth:`.OceanCurrent.step`), ``gens[ints[r, I_NROW] + 2 i]`` vehicle i's
        odometry (six normals a step, :meth:`.SensorNoise.odometry`) and ``+ 2 i + 1`` its
        sonar (three normals then one uniform, :meth:`.SensorNoise.sonar`).
    fmap : ndarray of int64, shape (R, V)
        ``fmap[r, s]``: the vehicle of the s-th follower in name order (the link's).
    u_tab : ndarray, shape (n_acoustic, n_u)
        The acoustic links' loss uniforms, row ``ints[r, I_AROW]``, in frame order.
    settle : float
        Time (s) from which the formation error is averaged.
    keep : bool
        Whether to write ``ev_flags`` and ``bc_flags``.
    o_ev, o_com, o_sat, o_f, o_late, o_div, ev_flags, bc_flags
        Outputs (initialised by ``auv_sim.batch._outputs``): ``o_ev[r, 2 i + j]`` (count,
        last, min gap, max gap) of vehicle i's actuator events on channel j;
        ``o_com[r]`` the same of the broadcasts, then the number sampled before step N;
        ``o_sat[r, i, j]`` steps with ``|tau_hat| > limit``; ``o_f[r, i]`` float metrics
        (layout ``O_*``); ``o_late[r]`` steps after the settle time; ``o_div[r]`` (step,
        vehicle) of the first non-finite state, else (-1, -1); with ``keep``,
        ``ev_flags[r, i, j, k]`` and ``bc_flags[r, k]`` are 1 at events.
    o_dl, o_ndl, o_link, o_lcnt, o_lfl, o_busy
        The acoustic link's outputs (``auv_sim.batch._link_outputs``):
        ``o_dl[row, i, n]`` = (delivery step, sample step) of follower i's n-th delivery,
        ``o_ndl[r, i]`` their number, the link's integer state, its counters, the frames
        in flight per follower, its time on air up to t_N (s).
    """
    for r in range(ints.shape[0]):
        n, nv, f = ints[r, I_N], ints[r, I_NV], flts[r]
        sensor, sea = sensor_constants(ints[r], f), current_constants(ints[r], f)
        plant, ctl = plant_constants(f), controller_constants(f)
        reach = res_kernels.reachable(plant[0], plant[3], plant[5], plant[6])
        act, com = actuator_constants(ints[r], f), communication_constants(ints[r], f)
        (x, y, son, son_raw, w, ref, cs, cmd, held, v_fd, hv, h_sample,
         y_int) = vehicle_state(x0[r])
        eta = np.full((x0.shape[1], 2), act[10])      # dynamic actuator trigger's eta
        obs = observer_state(ints[r, I_COMP], f, x0.shape[1])
        nav, trk, hist, hn, t_used = navigation_state(ints[r, I_NAV], f, x0.shape[1],
                                                      ints[r, I_HIST])
        n_hist = ints[r, I_HIST]
        navigating = ints[r, I_NAV] == 1
        bc, wire, gm = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, False), (0.0, 0.0, 0.0, 0.0)
        ceta = (com[8], com[8], com[8])               # dynamic link trigger's eta (u, v, r)
        chan, link_st = link_state(ints[r], f, nv, u_tab)
        # unpacked once: a tuple's member taken at every step costs two atomic updates of
        # its reference count
        si, sf, fs, fr, pend, ge, cnt, ev, evf, fx, fy, fz, lc, enc, u_r = link_st
        # the run's rows taken once (a view made at every step costs two atomic updates
        # of its reference count)
        table, g_r, fmap_r, o_ndl_r = refs[ints[r, I_REF]], guid[r], fmap[r], o_ndl[r]
        station, goal_r = ints[r, I_STATION], table[0]
        true_slot = sensor[0] and station == 0
        o_ev_r, evf_r, o_f_r, o_sat_r = o_ev[r], ev_flags[r], o_f[r], o_sat[r]
        for k in range(n + 1):
            if sensor[0]:
                draw_sensors(nv, gens, sensor[1], w)
            measure(k, nv, x, y, son, son_raw, w, sensor)
            if navigating:
                navigate(nv, y, nav, f)
            if nv > 1:
                if ints[r, I_CSIG] == 1:            # the leader's reference velocity
                    vel = (table[k, 3], table[k, 4], table[k, 5])
                else:
                    vel = (y[0, 3], y[0, 4], y[0, 5])
                fired, bc, ceta = broadcast(k, n, vel, bc, ceta, com, o_com, r)
                if fired and keep:
                    bc_flags[r, k] = 1
                if chan[0]:
                    acoustic_link(k, fired, x, bc, hv, h_sample, fmap_r, o_dl, o_ndl_r,
                                  plant[7], chan, si, sf, fs, fr, pend, ge, cnt, ev, evf,
                                  fx, fy, fz, lc, enc, u_r)
                else:
                    wire = ideal_link(k, fired, nv, bc, wire, hv, h_sample)
                guide(k, nv, y, son, hv, h_sample, v_fd, y_int, g_r, ref, ints[r, I_GUIDE],
                      navigating, trk, hist, n_hist, hn, t_used, f, station, goal_r)
            control(k, nv, y, table, ref, cs, cmd, held, eta, ctl, act, o_ev_r, evf_r, keep,
                    ints[r, I_COMP], obs, f, navigating, nav)
            record(k, n, nv, x, ref, cmd, held, g_r, true_slot, settle, ctl[0], plant[5],
                   plant[6], reach, o_f_r, o_sat_r, o_late, r)
            if k == n:
                break
            if sea[0] == 2:
                gm = gauss_markov(k, gens, sea, gm)
            integrate(nv, x, held, plant, sea, gm)
            bad = diverged(nv, x)
            if bad >= 0:
                o_div[r, 0], o_div[r, 1] = k + 1, bad
                break
        finish(n, nv, x, o_f_r, chan, link_st, o_link[r], o_lcnt[r], o_lfl[r], o_busy,
               r, plant[7])


# ------------------------------------------------------------------ a run's constants

@_stage
def sensor_constants(ir, f):
    """(noisy, first generator row, odometry sigmas (6), sonar sigmas (3), dropout p)."""
    so = (f[F_ODO], f[F_ODO + 1], f[F_ODO + 2], f[F_ODO + 3], f[F_ODO + 4], f[F_ODO + 5])
    ss = (f[F_SON], f[F_SON + 1], f[F_SON + 2])
    return ir[I_NOISE] == 1, ir[I_NROW], so, ss, f[F_SON + 3]


@_stage
def plant_constants(f):
    """(a, b, c, d, kappa, tau1_max, tau2_max, plant dt s) of :class:`.VehicleParams`."""
    return (f[F_A], f[F_B], f[F_C], f[F_D], f[F_KAPPA], f[F_T1M], f[F_T2M], f[F_PDT])


@_stage
def current_constants(ir, f):
    """(kind, generator row, constant (V_c, beta_c), gauss_markov's 8 constants)."""
    g = F_GM
    gm = (f[g], f[g + 1], f[g + 2], f[g + 3], f[g + 4], f[g + 5], f[g + 6], f[g + 7])
    return ir[I_CUR], ir[I_CROW], f[F_VC], f[F_BC], gm


@_stage
def controller_constants(f):
    """(controller dt s, k_h, the 20 constants of ``control_step``, omega_g rad/s)."""
    q = F_CONSTS
    p = (f[q], f[q + 1], f[q + 2], f[q + 3], f[q + 4], f[q + 5], f[q + 6], f[q + 7],
         f[q + 8], f[q + 9], f[q + 10], f[q + 11], f[q + 12], f[q + 13], f[q + 14],
         f[q + 15], f[q + 16], f[q + 17], f[q + 18], f[q + 19])
    return f[F_DT], f[F_KH], p, f[F_WG]


@_stage
def actuator_constants(ir, f):
    """(kind code, min steps, period steps, C0, C1, D0, D1, then the dynamic rule's theta,
    a, b, eta0) of the actuator trigger."""
    return (ir[I_AK], ir[I_AMIN], f[F_APER], f[F_AC], f[F_AC + 1], f[F_AC + 2],
            f[F_AC + 3], f[F_ADYN], f[F_ADYN + 1], f[F_ADYN + 2], f[F_ADYN + 3])


@_stage
def communication_constants(ir, f):
    """(kind code, min steps, period steps, A (3), B (3), then the dynamic rule's theta,
    a, b, eta0) of the communication trigger."""
    A = (f[F_CA], f[F_CA + 1], f[F_CA + 2])
    B = (f[F_CA + 3], f[F_CA + 4], f[F_CA + 5])
    return (ir[I_CK], ir[I_CMIN], f[F_CPER], A, B, f[F_CDYN], f[F_CDYN + 1], f[F_CDYN + 2],
            f[F_CDYN + 3])


@_stage
def vehicle_state(x0r):
    """The vehicles' arrays at step 0 (the table of the module docstring); x0r (V, 6)."""
    V = x0r.shape[0]
    cs = np.zeros((V, 12))
    cs[:, 2] = 1.0                     # h(0) = 1
    cs[:, 3] = 1.0                     # g(0) = 1
    cs[:, 5] = np.nan                  # no h factor cached
    cs[:, 6] = 1.0
    cs[:, 7] = np.nan                  # no transition of (59) cached
    return (x0r.copy(), np.zeros((V, 6)), np.zeros((V, 3)), np.zeros((V, 3)),
            np.zeros((V, 10)), np.zeros((V, 9)), cs, np.zeros((V, 5)), np.zeros((V, 2)),
            np.zeros(V), np.zeros((V, 3)), np.full(V, -1, np.int64), np.zeros(V))


@_stage
def observer_state(comp, f, V):
    """obs (V, 15): every vehicle's current observer (the 14 of
    :func:`auv_control.estimator_kernels.observer_prior`) and its water reference's sway v_w."""
    obs = np.zeros((V, 15))
    if comp:
        prior = est_kernels.observer_prior(f[F_OBS + 9])
        for i in range(V):
            for m in range(14):
                obs[i, m] = prior[m]
    return obs


@_stage
def navigation_state(on, f, V, H):
    """nav (V * NAV_SIZE): every vehicle's filter buffer
    (:func:`~auv_control.estimator_kernels.nav_prior`); trk (V * TRK_SIZE): every
    follower's tracker of the leader
    (:func:`~auv_control.estimator_kernels.tracker_prior`); hist (V * H * TRK_HS): each
    tracker's history of H steps (:func:`~auv_control.estimator_kernels.tracker_record`),
    hn (V,) the steps kept, t_used (V,) the sample step of the velocity it last replayed
    with (-1: none)."""
    nav = np.zeros(V * est_kernels.NAV_SIZE)
    trk = np.zeros(V * est_kernels.TRK_SIZE)
    hist = np.zeros(V * H * est_kernels.TRK_HS)
    if on:
        for i in range(V):
            est_kernels.nav_prior(nav, i * est_kernels.NAV_SIZE, f[F_NAV + 10])
            est_kernels.tracker_prior(trk, i * est_kernels.TRK_SIZE, f[F_NAV + 10])
    return nav, trk, hist, np.zeros(V, np.int64), np.full(V, -1, np.int64)


@_stage
def navigate(nv, y, nav, f):
    """1b. Navigation filter: every vehicle's update with its odometry ``y[i]``, whose
    estimate then replaces it (what the vehicle's broadcaster, guidance and controller
    read; :meth:`auv_control.controller.VehicleController.navigate`)."""
    for i in range(nv):
        o = i * est_kernels.NAV_SIZE
        for m in range(6):
            est_kernels.nav_update(nav, o, m, y[i, m], f[F_NAV + m])
        for m in range(6):
            y[i, m] = nav[o + m]


@_stage
def compensates(comp, i):
    """Whether vehicle i's controller compensates the current (``CurrentCompensationConfig
    .applies_to``)."""
    if comp == 3:
        return True
    return comp == 1 and i == 0 or comp == 2 and i > 0


@_stage
def link_state(ir, f, nv, u_tab):
    """The acoustic link's constants and state, as :class:`.AcousticLink` keeps them.

    Returns
    -------
    chan : tuple
        (acoustic, frame bound, table row).
    state : tuple of ndarray
        (si, sf, fs, fr, pend, ge, cnt, ev, evf, fx, fy, fz) of
        :mod:`auv_sim.sea.channel.kernels` (empty on an ideal link), then the link
        constants lc (LC_SIZE,), the u, v, r field bounds enc (9,) and the run's loss
        uniforms u_r.
    """
    acoustic = ir[I_CH] == 1 and nv > 1
    cap, arow = ir[I_LCAP], ir[I_AROW]
    nf = nv - 1 if acoustic else 0
    si = np.zeros(lk.LI_SIZE, np.int64)
    si[lk.LI_QSTEP] = -1
    si[lk.LI_NF] = nf
    sf = np.zeros(lk.LF_SIZE)
    sf[lk.LF_BUSY] = -np.inf
    u_r = u_tab[arow] if acoustic else u_tab[0:0].ravel()
    state = (si, sf, np.zeros(cap, np.int64), np.zeros(cap * lk.FR_SIZE),
             np.zeros(cap * nf, np.int64), np.zeros(nf, np.int64),
             np.zeros(3 * nf, np.int64), np.zeros(3 * nf * cap, np.int64),
             np.zeros(2 * nf * cap), np.zeros(nf), np.zeros(nf), np.zeros(nf),
             f[F_LC:F_LC + lk.LC_SIZE], f[F_ENC:F_ENC + 9], u_r)
    chan = (acoustic, cap, arow)
    return chan, state


# ------------------------------------------------------------------------ the stages

@_stage
def draw_sensors(nv, gens, nrow, w):
    """The sensors' draws of a step into ``w`` (V, 10): vehicle i's six odometry normals
    (``w[i, :6]``) and a follower's sonar, three normals and the dropout uniform
    (``w[i, 6:]``), each from its own stream (the order of the vehicles is immaterial)."""
    for i in range(nv):
        rg = gens[nrow + 2 * i]
        for m in range(6):
            w[i, m] = rg.standard_normal()
        if i > 0:
            rg = gens[nrow + 2 * i + 1]
            for m in range(6, 9):
                w[i, m] = rg.standard_normal()
            w[i, 9] = rg.random()              # drawn at every sample, the first too


@_stage
def measure(k, nv, x, y, son, son_raw, w, sensor):
    """1. Measurement: ``y[i]`` of every vehicle, ``son[i]`` of every follower.

    Ideal sensors: :func:`auv_sim.measurement.measure` (psi through the quaternion and
    back); each follower's sonar is the leader's measured pose. Noisy: each channel
    :func:`~auv_sim.sea.sensors.perturb` ed by its draw in ``w`` first; the sonar samples
    the leader's **true** pose, a lost sample (never the first) holding the last.
    """
    noisy, nrow, so, ss, p_drop = sensor
    for i in range(nv):                    # the leader first: its y[0] is the sonar's
        if noisy:
            for m in range(6):
                y[i, m] = sensors.perturb(x[i, m], so[m], w[i, m])
            y[i, 2] = measurement.roundtrip_yaw(y[i, 2])
            if i > 0:
                if k == 0 or not sensors.sonar_lost(w[i, 9], p_drop):
                    for m in range(3):
                        son_raw[i, m] = sensors.perturb(x[0, m], ss[m], w[i, 6 + m])
                son[i, 0], son[i, 1] = son_raw[i, 0], son_raw[i, 1]
                son[i, 2] = measurement.roundtrip_yaw(son_raw[i, 2])
        else:
            yi = measurement.measure((x[i, 0], x[i, 1], x[i, 2], x[i, 3], x[i, 4], x[i, 5]))
            for m in range(6):
                y[i, m] = yi[m]
            if i > 0:
                son[i, 0], son[i, 1], son[i, 2] = y[0, 0], y[0, 1], y[0, 2]


@_stage
def broadcast(k, n, vel, bc, ceta, com, o_com, r):
    """2. Leader broadcaster: trigger (124)-(126) on the leader's velocity ``vel``
    (u, v, r): measured, or its reference's (``signal``), ``bc`` the one it holds (the
    last broadcast); the dynamic rule (``joint_dynamic_fires``) with the channels' eta
    ``ceta`` at t_k, stepped to t_{k+1} with the slack after the decision
    (``dynamic_eta``).

    Returns (fired, the velocity held after step k, eta at k + 1); an event folds into
    ``o_com[r]`` and, sampled before step n, counts as received (the last one is never
    delivered).
    """
    ck, cmin, cper, A, B, cth, ca, cb, _ = com
    if ck == 0:
        fired = True
    elif ck == 1:
        fired = ctrl_kernels.joint_fires(k, o_com[r, 1], vel, bc, A, B, cmin)
    elif ck == 3:
        fired = ctrl_kernels.joint_dynamic_fires(k, o_com[r, 1], ceta, vel, bc, A, B, cth,
                                                 cmin)
    else:
        fired = ctrl_kernels.periodic_fires(k, o_com[r, 0], cper)
    held = vel if fired else bc
    if ck == 3:
        ceta = (ctrl_kernels.dynamic_eta(ceta[0], vel[0], held[0], A[0], B[0], ca, cb),
                ctrl_kernels.dynamic_eta(ceta[1], vel[1], held[1], A[1], B[1], ca, cb),
                ctrl_kernels.dynamic_eta(ceta[2], vel[2], held[2], A[2], B[2], ca, cb))
    if fired:
        _event(o_com, r, k)
        if k < n:
            o_com[r, 4] += 1
    return fired, held, ceta


@_stage
def ideal_link(k, fired, nv, bc, wire, hv, h_sample):
    """2'. The ideal link: a delay line, what the broadcaster sent at step k (``bc``, if it
    fired) arrives in every follower's ``hv`` at step k + 1 (its sample step k in
    ``h_sample``).

    ``wire`` = (u, v, r, in flight); returns it after step k.
    """
    for i in range(1, nv):
        if wire[3]:
            hv[i, 0], hv[i, 1], hv[i, 2] = wire[0], wire[1], wire[2]
            h_sample[i] = k - 1
    if fired:
        return bc[0], bc[1], bc[2], True
    return wire[0], wire[1], wire[2], False


@_stage
def acoustic_link(k, fired, x, bc, hv, h_sample, fmap_r, o_dl, o_ndl_r, pdt, chan, si, sf,
                  fs, fr, pend, ge, cnt, ev, evf, fx, fy, fz, lc, enc, u_r):
    """2'. The acoustic link: offered the broadcast of step k (if it fired), delivers into
    ``hv`` what arrives at step k.

    :func:`auv_sim.sea.channel.kernels.link_offer` from the leader's true position at
    t_k = k dt, ``link_advance``, then ``link_resolve`` at the followers' true positions;
    a follower keeps a delivery only when it is newer than the one it holds,
    DCCL-quantised (``dccl_index``/``dccl_value``). The link's state and constants are
    those of :func:`link_state`, one argument each (see :func:`simulate`).
    """
    acoustic, cap, arow = chan
    t_k = k * pdt
    if si[lk.LI_SENT] + 2 > cap:
        raise RuntimeError('batch: acoustic link frame bound exceeded')
    if fired:
        lk.link_offer(si, sf, fs, fr, pend, ge, u_r, lc, k, t_k, bc[0], bc[1], bc[2],
                      x[0, 0], x[0, 1], 0.0)
    lk.link_advance(si, sf, fs, fr, pend, ge, u_r, lc, t_k)
    if si[lk.LI_OPEN] >= si[lk.LI_SENT]:
        return                             # nothing on its way: nothing to resolve
    for s in range(fx.shape[0]):
        fx[s], fy[s] = x[fmap_r[s], 0], x[fmap_r[s], 1]
    n_ev = lk.link_resolve(si, fr, pend, cnt, lc, t_k, fx, fy, fz, ev, evf)
    for e in range(n_ev):
        if ev[3 * e + 2] != lk.E_DELIVERED:
            continue
        j, fi = ev[3 * e], fmap_r[ev[3 * e + 1]]
        nd = o_ndl_r[fi]
        o_dl[arow, fi, nd, 0], o_dl[arow, fi, nd, 1] = k, fs[j]
        o_ndl_r[fi] = nd + 1
        if fs[j] > h_sample[fi]:
            h_sample[fi] = fs[j]
            b0 = j * lk.FR_SIZE + lk.FR_U
            for m in range(3):
                lo, hi, res = enc[3 * m], enc[3 * m + 1], enc[3 * m + 2]
                hv[fi, m] = ch_encoding.dccl_value(
                    ch_encoding.dccl_index(fr[b0 + m], lo, hi, res), lo, res)


@_stage
def guide(k, nv, y, son, hv, h_sample, v_fd, y_int, g, ref, kind, navigating, trk, hist, H,
          hn, t_used, f, station, goal):
    """3. Follower guidance: ``ref[i]`` of every follower at step k, ``v_fd`` (and
    ``y_int``) to k + 1.

    ``kind`` 0 (LOS): :func:`auv_formation.kernels.slot_and_los` from the sonar pose and
    the follower's measured position, :func:`~auv_formation.kernels.virtual_structure`
    from the leader velocity it holds; 1 (slot):
    :func:`~auv_formation.kernels.slot_reference` from the same; 2 (integral LOS):
    :func:`~auv_formation.kernels.ilos_heading` (``y_int`` its state) and the virtual
    structure. g (V, NG): the guidance constants; psi_d round-tripped as the reference
    message carries it. With the navigation filter the leader's pose is the
    follower's tracker's (``trk`` from i TRK_SIZE: updated with the sonar, predicted with
    the held leader velocity after the guidance, its drift added to that velocity;
    :class:`auv_formation.guidance.FollowerGuidance`); with ``H`` steps of history
    (``hist``), a velocity sampled later than the one it last took (``h_sample`` against
    ``t_used``) first re-runs it from that sample step
    (:func:`~auv_control.estimator_kernels.tracker_replay`).
    ``station`` 1: the formation stops at its goal (``goal``, the leader's reference row,
    x, y, psi first), which replaces the leader's pose, and its velocity is 0.
    """
    for i in range(1, nv):
        xl, yl, pl = son[i, 0], son[i, 1], son[i, 2]
        if navigating:
            o_t = i * est_kernels.TRK_SIZE
            if H > 0:
                o_h = i * H * est_kernels.TRK_HS
                if h_sample[i] > t_used[i]:
                    t_used[i] = h_sample[i]
                    est_kernels.tracker_replay(
                        trk, o_t, hist, o_h, H, hn[i], h_sample[i], hv[i, 0], hv[i, 1],
                        hv[i, 2], f[F_NAV + 16], f[F_NAV + 17], f[F_NAV + 18],
                        f[F_NAV + 19], f[F_NAV + 20], f[F_NAV + 21])
                est_kernels.tracker_record(hist, o_h, H, hn[i], trk, o_t, k, xl, yl, pl,
                                           g[i, 7])
                hn[i] += 1
            est_kernels.tracker_update(trk, o_t, xl, yl, pl, f[F_NAV + 16], f[F_NAV + 17],
                                       f[F_NAV + 18])
            xl, yl, pl = trk[o_t], trk[o_t + 1], trk[o_t + 2]
            u_l, v_l, r_l = est_kernels.tracker_velocity(trk, o_t, hv[i, 0], hv[i, 1],
                                                         hv[i, 2])
            est_kernels.tracker_predict(trk, o_t, hv[i, 0], hv[i, 1], hv[i, 2], g[i, 7],
                                        f[F_NAV + 19], f[F_NAV + 20], f[F_NAV + 21])
        else:
            u_l, v_l, r_l = hv[i, 0], hv[i, 1], hv[i, 2]
        if station:
            xl, yl, pl = goal[0], goal[1], goal[2]
            u_l = v_l = r_l = 0.0
        if kind == 1:
            s = guid_kernels.slot_reference(
                xl, yl, pl, y[i, 0], y[i, 1], u_l, v_l, r_l, v_fd[i], g[i, 0], g[i, 1],
                g[i, 5], g[i, 6], g[i, 7], g[i, 2])
            x_fd, y_fd, psi_fd, u_fd, udot_fd, vdot_fd, v_next = (s[0], s[1], s[2], s[3],
                                                                   s[6], s[7], s[11])
        else:
            if kind == 2:
                x_fd, y_fd, psi_fd, _, _, y_int[i] = guid_kernels.ilos_heading(
                    xl, yl, pl, y[i, 0], y[i, 1], g[i, 0], g[i, 1], g[i, 2], g[i, 3],
                    g[i, 8], y_int[i], g[i, 7])
            else:
                x_fd, y_fd, psi_fd, _, _ = guid_kernels.slot_and_los(
                    xl, yl, pl, y[i, 0], y[i, 1], g[i, 0], g[i, 1], g[i, 2], g[i, 3])
            u_fd, vdot_fd, udot_fd, v_next = guid_kernels.virtual_structure(
                u_l, v_l, r_l, v_fd[i], g[i, 4], g[i, 5], g[i, 6], g[i, 7])
        rf = (x_fd, y_fd, measurement.roundtrip_yaw(psi_fd), u_fd, v_fd[i], r_l,
              udot_fd, vdot_fd, 0.0)
        for m in range(9):
            ref[i, m] = rf[m]
        v_fd[i] = v_next


@_stage
def control(k, nv, y, table, ref, cs, cmd, held, eta, ctl, act, o_ev_r, ev_flags_r, keep,
            comp, obs, f, navigating, nav):
    """4. Controllers: ``cmd`` and the held ``held`` of every vehicle at step k.

    The leader (single AUV) takes its reference from the tabulated schedule ``table[k]``
    (table (N + 1, 9)) into ``ref[0]``; :func:`auv_control.kernels.control_step` then
    advances ``cs`` to k + 1, and the actuator trigger (97) (continuous: every step;
    ``relative_fires`` per channel; ``dynamic_fires`` per channel, with ``eta`` (V, 2) at
    t_k, then ``dynamic_eta`` steps it to t_{k+1}; ``periodic_fires``) re-samples
    ``held``; events fold into ``o_ev_r[2 i + j]``. No vehicle reads another's outputs of step k: the engine's
    order (followers first) is immaterial. A vehicle that compensates the current
    (``comp``, :func:`compensates`) first updates its observer ``obs[i]`` with its
    measured (u, v) and hands the law :func:`~auv_control.estimator_kernels.water_state` and
    :func:`~auv_control.estimator_kernels.water_reference` (``ref`` keeps the reference over
    ground, as the record does); after the trigger it predicts with the held tau1
    (:class:`auv_control.current_observer.CurrentObserver`'s order).
    """
    dt, k_h, p, omega_g = ctl
    ak, amin, aper, C0, C1, D0, D1, ath, aa, ab, _ = act
    for i in range(nv):
        if i == 0:
            for m in range(9):
                ref[0, m] = table[k, m]
        rf = (ref[i, 0], ref[i, 1], ref[i, 2], ref[i, 3], ref[i, 4], ref[i, 5], ref[i, 6],
              ref[i, 7], ref[i, 8])
        st = (y[i, 0], y[i, 1], y[i, 2], y[i, 3], y[i, 4], y[i, 5])
        water = comp > 0 and compensates(comp, i)
        o = (obs[i, 0], obs[i, 1], obs[i, 2], obs[i, 3], obs[i, 4], obs[i, 5], obs[i, 6],
             obs[i, 7], obs[i, 8], obs[i, 9], obs[i, 10], obs[i, 11], obs[i, 12],
             obs[i, 13])
        if water:
            if navigating:                  # the filter's current
                c_x, c_y = nav[i * est_kernels.NAV_SIZE + 6], nav[i * est_kernels.NAV_SIZE + 7]
            else:
                o = est_kernels.observer_update(o, st[3], st[4], f[F_OBS + 4])
                c_x, c_y = o[2], o[3]
            wr = est_kernels.water_reference(rf, c_x, c_y, obs[i, 14], f[F_OBS + 7],
                                              f[F_OBS + 1], f[F_OBS + 2], f[F_OBS + 8])
            obs[i, 14] = wr[9]
            rf = (wr[0], wr[1], wr[2], wr[3], wr[4], wr[5], wr[6], wr[7], wr[8])
            st = est_kernels.water_state(st, c_x, c_y)
        if rf[5] != cs[i, 5]:              # h_decay only when r_d changes (as the scalar)
            cs[i, 5] = rf[5]
            cs[i, 6] = ctrl_kernels.h_decay(k_h, rf[5], dt)
        if rf[3] != cs[i, 7]:              # g_transition only when u_d changes
            cs[i, 7] = rf[3]
            phi = ctrl_kernels.g_transition(p[12], omega_g, rf[3], dt)
            for m in range(4):
                cs[i, 8 + m] = phi[m]
        out = ctrl_kernels.control_step(
            st, rf,
            (cs[i, 0], cs[i, 1], cs[i, 2], cs[i, 3], cs[i, 4]), cs[i, 6],
            (cs[i, 8], cs[i, 9], cs[i, 10], cs[i, 11]), p)
        for m in range(5):
            cmd[i, m] = out[m]
            cs[i, m] = out[6 + m]
        if ak == 0:
            f0 = f1 = True
        elif ak == 1:
            f0 = ctrl_kernels.relative_fires(k, o_ev_r[2 * i, 1], out[0], held[i, 0], C0,
                                             D0, amin)
            f1 = ctrl_kernels.relative_fires(k, o_ev_r[2 * i + 1, 1], out[1], held[i, 1],
                                             C1, D1, amin)
        elif ak == 3:
            f0 = ctrl_kernels.dynamic_fires(k, o_ev_r[2 * i, 1], eta[i, 0], out[0],
                                            held[i, 0], C0, D0, ath, amin)
            f1 = ctrl_kernels.dynamic_fires(k, o_ev_r[2 * i + 1, 1], eta[i, 1], out[1],
                                            held[i, 1], C1, D1, ath, amin)
        else:
            f0 = f1 = ctrl_kernels.periodic_fires(k, o_ev_r[2 * i, 0], aper)
        if f0:
            held[i, 0] = out[0]
            _event(o_ev_r, 2 * i, k)
            if keep:
                ev_flags_r[i, 0, k] = 1
        if f1:
            held[i, 1] = out[1]
            _event(o_ev_r, 2 * i + 1, k)
            if keep:
                ev_flags_r[i, 1, k] = 1
        if ak == 3:
            eta[i, 0] = ctrl_kernels.dynamic_eta(eta[i, 0], out[0], held[i, 0], C0, D0, aa, ab)
            eta[i, 1] = ctrl_kernels.dynamic_eta(eta[i, 1], out[1], held[i, 1], C1, D1, aa, ab)
        if navigating:
            o_n = i * est_kernels.NAV_SIZE
            est_kernels.nav_jacobian(nav, o_n, f[F_NAV + 11], f[F_NAV + 12], f[F_NAV + 13],
                                      f[F_NAV + 14], f[F_NAV + 15], dt)
            est_kernels.nav_mean(nav, o_n, held[i, 0], held[i, 1], f[F_T1M], f[F_T2M],
                                  f[F_NAV + 11], f[F_NAV + 12], f[F_NAV + 13],
                                  f[F_NAV + 14], f[F_NAV + 15], dt)
            est_kernels.nav_covariance(nav, o_n, dt, f[F_NAV + 6], f[F_NAV + 7],
                                        f[F_NAV + 8], f[F_NAV + 9])
        elif water:
            o = est_kernels.observer_predict(o, y[i, 2], y[i, 5], held[i, 0], f[F_OBS + 3],
                                              f[F_OBS], f[F_OBS + 1], f[F_OBS + 2],
                                              f[F_OBS + 8], f[F_OBS + 5], f[F_OBS + 6])
            for m in range(14):
                obs[i, m] = o[m]


@_stage
def record(k, n, nv, x, ref, cmd, held, g, noisy, settle, dt, t1m, t2m, reach, o_f_r,
           o_sat_r, o_late, r):
    """Fold step k into the summary's statistics (what ``summarize`` reads of a record).

    Per vehicle: max ``|tau_hat|`` and ``|tau|`` (m/s^2, rad/s^2), steps saturated, at step n the
    errors (49) and (x_d, y_d); from ``settle`` (s) on, the chattering (sign changes of
    tau, variation of tau_hat between consecutive settled steps). Per follower: its
    distance (m) to the slot (112) summed and maxed from ``settle`` on, the slot at step
    n: the guidance's, or with noisy sensors the true one behind the leader's true pose
    (``slot_from_pose``; g (V, NG) the guidance constants, offsets first); at every step
    its slot's demand from the leader's true velocity against ``reach`` (u_max m/s,
    r_max rad/s). The equations: :mod:`auv_sim.results.kernels`.
    """
    late = k * dt >= settle
    cp = sp = 0.0
    if noisy and nv > 1:
        cp, sp = math.cos(x[0, 2]), math.sin(x[0, 2])
    for i in range(nv):
        if i == 0 and late:
            o_late[r] += 1
        if i > 0:
            if noisy:
                tx = x[0, 0] + cp * g[i, 0] - sp * g[i, 1]
                ty = x[0, 1] + sp * g[i, 0] + cp * g[i, 1]
            else:
                tx, ty = ref[i, 0], ref[i, 1]
            if k == n:
                o_f_r[i, O_SX], o_f_r[i, O_SY] = tx, ty
            if late:
                dist = math.hypot(x[i, 0] - tx, x[i, 1] - ty)
                o_f_r[i, O_LSUM] += dist
                if dist > o_f_r[i, O_LMAX]:
                    o_f_r[i, O_LMAX] = dist
            s2 = res_kernels.slot_speed_sq(x[0, 3], x[0, 4], x[0, 5], g[i, 0], g[i, 1])
            if res_kernels.demand_over(s2, x[0, 5], reach[0], reach[1]):
                o_f_r[i, O_DN] += 1.0
            if s2 > o_f_r[i, O_DS2]:
                o_f_r[i, O_DS2] = s2
            if abs(x[0, 5]) > o_f_r[i, O_DR]:
                o_f_r[i, O_DR] = abs(x[0, 5])
        if late:
            for j in range(2):
                if o_late[r] > 1:          # the step before was settled too
                    if res_kernels.sign_change(o_f_r[i, O_PC + j], cmd[i, j]):
                        o_f_r[i, O_SC + j] += 1.0
                    o_f_r[i, O_TV + j] += res_kernels.variation(o_f_r[i, O_PH + j],
                                                                held[i, j])
                o_f_r[i, O_PC + j], o_f_r[i, O_PH + j] = cmd[i, j], held[i, j]
        h1, h2 = abs(held[i, 0]), abs(held[i, 1])
        if h1 > o_f_r[i, O_MT1]:           # not max(): a nan never replaces a maximum
            o_f_r[i, O_MT1] = h1
        if h2 > o_f_r[i, O_MT2]:
            o_f_r[i, O_MT2] = h2
        if abs(cmd[i, 0]) > o_f_r[i, O_MC1]:
            o_f_r[i, O_MC1] = abs(cmd[i, 0])
        if abs(cmd[i, 1]) > o_f_r[i, O_MC2]:
            o_f_r[i, O_MC2] = abs(cmd[i, 1])
        if h1 > t1m:
            o_sat_r[i, 0] += 1
        if h2 > t2m:
            o_sat_r[i, 1] += 1
        if k == n:
            o_f_r[i, O_EX], o_f_r[i, O_EY], o_f_r[i, O_EP] = cmd[i, 2], cmd[i, 3], cmd[i, 4]
            o_f_r[i, O_XD], o_f_r[i, O_YD] = ref[i, 0], ref[i, 1]


@_stage
def gauss_markov(k, gens, sea, gm):
    """The gauss_markov current of step k: :meth:`.OceanCurrent.step` from its generator
    (the engine's draws at step N are never used). gm = (x, y, V_c m/s, beta_c rad),
    the deviations of step k - 1 first; returns those of step k."""
    kind, crow, V_c, beta_c, p = sea
    rg = gens[crow]
    w_speed, w_direction = rg.standard_normal(), rg.standard_normal()
    gx, gy = current.gauss_markov_update(k == 0, gm[0], gm[1], w_speed, w_direction, p[2],
                                         p[3], p[4], p[5], p[6], p[7])
    V_c, beta_c = current.gauss_markov_current(p[0], p[1], gx, gy)
    return gx, gy, V_c, beta_c


@_stage
def integrate(nv, x, held, plant, sea, gm):
    """5. Plant: ``x`` from step k to k + 1, one RK4 step holding sat(tau_hat_k) and the
    current of step k over [t_k, t_{k+1}) (:func:`auv_sim.model.rk4_plant_step`, or
    ``rk4_plant_step_with_current``: constant ``sea[2:4]``, gauss_markov ``gm[2:4]``)."""
    a, b, c, d, kappa, t1m, t2m, pdt = plant
    kind = sea[0]
    V_c, beta_c = (sea[2], sea[3]) if kind == 1 else (gm[2], gm[3])
    for i in range(nv):
        xi = (x[i, 0], x[i, 1], x[i, 2], x[i, 3], x[i, 4], x[i, 5])
        t1, t2 = model.saturate(held[i, 0], t1m), model.saturate(held[i, 1], t2m)
        if kind == 0:
            xn = model.rk4_plant_step(xi, t1, t2, pdt, a, b, c, d, kappa)
        else:
            xn = model.rk4_plant_step_with_current(xi, t1, t2, pdt, a, b, c, d, kappa,
                                                   V_c, beta_c)
        for m in range(6):
            x[i, m] = xn[m]


@_stage
def diverged(nv, x):
    """The first vehicle whose state is not finite, else -1 (:class:`.Diverged`)."""
    for i in range(nv):
        for m in range(6):
            if not math.isfinite(x[i, m]):
                return i
    return -1


@_stage
def finish(n, nv, x, o_f_r, chan, state, o_link_r, o_lcnt_r, o_lfl_r, o_busy, r, pdt):
    """End of run r: the final states into ``o_f_r``; the acoustic link's integer state,
    counters, frames in flight per follower and time on air up to t_n = n dt (s)."""
    for i in range(nv):
        for m in range(6):
            o_f_r[i, O_X + m] = x[i, m]
    if not chan[0]:
        return
    si, sf, fs, fr, pend, ge, cnt, ev, evf, fx, fy, fz, lc, enc, u_r = state
    for m in range(lk.LI_SIZE):
        o_link_r[m] = si[m]
    for m in range(cnt.shape[0]):
        o_lcnt_r[m] = cnt[m]
    for s in range(fx.shape[0]):
        o_lfl_r[s] = lk.link_in_flight(si, pend, s)
    o_busy[r] = lk.link_busy_time(fr, si[lk.LI_SENT], n * pdt)


@_stage
def _event(o, row, k):
    """Fold an event at step k into ``o[row]`` = (count, last, min gap, max gap),
    ``o[row, 1]`` the previous event's step (-1: none)."""
    if o[row, 1] >= 0:
        gap = k - o[row, 1]
        if o[row, 2] < 0 or gap < o[row, 2]:
            o[row, 2] = gap
        if gap > o[row, 3]:
            o[row, 3] = gap
    o[row, 0] += 1
    o[row, 1] = k


#: The functions :func:`simulate` calls (registered with numba as they are defined).
STAGES = (sensor_constants, plant_constants, current_constants, controller_constants,
          actuator_constants, communication_constants, vehicle_state, link_state,
          draw_sensors, measure, broadcast, ideal_link, acoustic_link, guide, control,
          record, gauss_markov, integrate, diverged, finish, _event)
