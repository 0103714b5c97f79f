"""Every iteration count, learning rate and loss weight of the pose optimiser, in one place.

Defaults are the paper's values (section "Keypoint-Guided Stable Pose Optimization" and the authors'
configuration listed in PROTOCOL.md): stage 1 is the closed-form weighted registration of the mean-pose
part centres to the keypoint targets; stage 2 is 200 Adam steps at lr 5e-2 on global pose and finger
pose to the keypoints; stage 3 is Adam at lr 5e-3 on shape and pose with
``0.2 L_kp + 0.1 L_c + 0.5 L_pene + 0.01 (|theta|^2 + |beta|^2)``.

The paper gives no iteration count for stage 3; ``stage3_steps`` is ours. The joint-limit projection and
the self-penetration term are additions the paper does not list (the issue asks for them).
"""

from __future__ import annotations

from dataclasses import dataclass, replace


@dataclass(frozen=True)
class OptimConfig:
    """Configuration of :func:`forcegrasp.model.optimize.optimize_grasp`.

    Attributes (units in the names; distances in metres):
        stage2_steps: Adam steps of stage 2 (keypoints only).
        stage2_lr: Adam learning rate of stage 2.
        stage3_steps: Adam steps of stage 3 (the full loss); not given in the paper.
        stage3_lr: Adam learning rate of stage 3.
        w_kp, w_contact, w_pene, w_reg: the paper's stage-3 weights.
        w_self_pene: weight of the self-penetration term (ours).
        kp_offset_m: keypoint targets lie this far outside the surface (the paper's r = 5 mm); only used
            when the optimiser builds targets itself.
        contact_threshold: object points with target contact above this take part in the contact term
            with their target part's distance; the others use the distance to the whole hand.
        self_pene_radius_m: finger capsule radius of the self-penetration term.
        early_stop_rel: stop a stage when the mean loss changed by less than this fraction over
            ``early_stop_window`` steps.
        early_stop_window: see above.
        min_steps: never stop a stage before this many steps.
        optimise_betas: stage 3 also optimises the 10 shape coefficients (the paper: min over beta, theta).
        inside_test: add the hand-inside test at object points to the penetration term.
        pene_sdf_margin_m: hand vertices count as penetrating when the object SDF is below ``-margin``.
        kp_scale_per_m2, pene_scale_per_m: unit scales (see below).
        stage2_transl_lr_scale: the translation's learning rate is the stage lr times this (the paper's
            lr suits radians; 5e-2 m steps would throw the hand off the object).
        nn_every: refresh the nearest hand vertex per (object point, part) every this many steps
            (the distances themselves are recomputed, differentiably, every step).
        init_jitter_rad, init_jitter_m: batch elements after the first that share the same keypoints
            start from the stage-1 pose perturbed by a seeded random rotation / translation of this size
            (the first element always starts exactly at the closed-form solution).
        stage1_flips: also start stage 2 from the two half-turns of the stage-1 fit about the
            keypoint targets' in-plane axes (``registration.flipped_registrations``) and go on to
            stage 3 with whichever of the three ends stage 2 with the least ``w_kp`` L_kp + ``w_pene``
            L_pene (SDF half); ours, not the paper's.
        stage2_w_pene: weight of the SDF half of L_pene in stage 2 (0: the paper's keypoints only).
    """

    stage2_steps: int = 200
    stage2_lr: float = 5e-2
    stage3_steps: int = 200
    stage3_lr: float = 5e-3
    w_kp: float = 0.2
    w_contact: float = 0.1
    w_pene: float = 0.5
    w_reg: float = 0.01
    w_self_pene: float = 0.1
    kp_offset_m: float = 0.005
    contact_threshold: float = 0.11
    self_pene_radius_m: float = 0.007
    early_stop_rel: float = 1e-4
    early_stop_window: int = 20
    min_steps: int = 30
    optimise_betas: bool = True
    inside_test: bool = True
    pene_sdf_margin_m: float = 0.0
    # Loss scales. The paper's losses are sums over metres (keypoint), contact values, and penetration
    # depths; these turn metre-valued terms into roughly unit-sized ones so the paper's weights balance.
    kp_scale_per_m2: float = 1.0e4
    pene_scale_per_m: float = 1.0e2
    stage2_transl_lr_scale: float = 0.1
    nn_every: int = 10
    init_jitter_rad: float = 0.1
    init_jitter_m: float = 0.005
    stage1_flips: bool = False
    stage2_w_pene: float = 0.0

    def with_(self, **kw: object) -> OptimConfig:
        """A copy with some fields replaced."""
        return replace(self, **kw)  # type: ignore[arg-type]


GENERATOR_STAGE2_W_PENE = 0.5


def generator_optim_config() -> OptimConfig:
    """The optimiser of the generator methods (``force-aware``, ``avg-force``, ``no-force`` and their
    ``-checked`` / ``-held`` variants): the paper's, with the SDF half of L_pene also in stage 2, at
    stage 3's weight ``w_pene`` (``stage2_w_pene``).

    The paper's stage 2 fits the keypoints alone and so may pass the hand through the object, which
    stage 3 does not undo. On 240 grasps of training objects (``benchmarks/results/
    stage2_pene_trial``; the shipped generator, 8 draws per grasp) the term raised the stable rate
    from 77.9 to 87.5 % and the 1 s rate from 48.3 to 58.3 %.
    """
    return OptimConfig(stage2_w_pene=GENERATOR_STAGE2_W_PENE)


@dataclass(frozen=True)
class SynthConfig:
    """Configuration of the physics-only synthesizer :func:`forcegrasp.model.optimize.synthesize`.

    Attributes:
        candidates_per_grasp: candidates generated (and optimised) per returned grasp.
        candidate_pool_min: the pool holds at least this many candidates in all, whatever ``n``
            (``pool_size``): a floor for small requests that does not grow with ``n``.
        batch_size: candidates optimised together.
        steps: Adam steps of the contact / penetration / force-closure optimisation.
        lr_rot, lr_transl, lr_pose: Adam learning rates (axis-angle rad, metres, finger rad).
        start_offset_m: the palm starts this far off the surface along the approach.
        approach_shares: (band, share) pairs of the approach directions: ``below`` (palm under
            the object, cosine with up 0.85-1), ``side`` (-0.5-0.5), ``above`` (-1 to -0.5); see
            ``candidates.approach_direction``. Against gravity is one option among several.
        local_radius_m: the object's local size at a candidate's contact is measured over the
            object points within this distance of it.
        size_rule: choose the grasp type from the local size and the spin from the thin
            direction (``candidates``); False gives the old uniform types and random spin.
        spin_jitter_rad: standard deviation of the spin about the thin-direction alignment.
        span_rule: measure the object's whole cross-section across each approach instead of a
            patch (``candidates.cross_span``): of ``span_tries`` approaches drawn in the band,
            one where the object is at most ``wrap_max_width_m`` wide across the closing
            direction is taken (the narrowest when none is), and the type and spin follow that
            width. Of the fitting approaches, those whose surface point lies within
            ``span_com_slack_m`` of the nearest one to the centre of mass are drawn from.
            ``span_slab_m`` is the half-width of the hand's slab along the knuckles. Off: on 96
            grasps of 8 large training objects it raised the opposition share (66 -> 77 %) and
            cut the tray share (25 -> 15 %) but not the MuJoCo 1 s hold (8.3 % either way), and
            on the smaller objects of the enclosure trial the top-ranked grasp held 1 s in
            20.8 % against 45.8 % (``benchmarks/results/span_trial``).
        span_pinch_share: with ``span_rule``, this share of the candidates whose cross-section
            is at most ``span_pinch_max_width_m`` wide become a ``span_pinch_type`` pinch across
            the whole width: the pads opened to the width plus ``span_pinch_clearance_m``, their
            centre ``span_pinch_inset_m`` past the surface (at most 0.4 of the object's depth
            along the approach), so that thumb and fingers straddle the object. 0: at 0.6 the
            large objects' 1 s hold fell to 2-4 % (``benchmarks/results/span_trial``).
        squeeze_depth_m: after contact, the squeezing parts (the thumb pad and the pre-shape's
            opposing pads and palm) are pulled this deep into the object and their vertices are
            not penalised down to this depth (the target of 1-3 mm of the issue).
        squeeze_cap_m: hard cap on any hand vertex's depth (penalised with ``w_cap``).
        squeeze_start: share of the steps after which the squeeze starts (contact first).
        w_oppose: weight of the pad-opposition term (the thumb pad's contact and the best
            opposing finger pad's contact on opposite sides, along the surface normals).
        w_cap: weight of the depth cap.
        w_cover: weight of the escape-cover pull (``grip.escape_cover_term``) during the squeeze:
            for each escape direction of the enclosure, the hand vertex near the surface that
            would close it is pulled into the object.
        w_antipode: weight of the antipode pull (``grip.antipode_term``, centimetres): a finger
            pad is pulled to where the ray from the thumb pad along the inward normal leaves the
            object, or the thumb pad to a finger pad's, so that the pads face each other on
            opposite faces. At 3 (the default since 2026-12-15), on 96 grasps of training objects
            (set S) the MuJoCo 1 s hold went from 21.9 % to 22.9 %, PyBullet's 35-step stable
            rate from 53.1 % to 63.5 % and pad opposition from 73 % to 86 %
            (``benchmarks/results/squeeze_trial_s5``, which corrects the span trial's row); on HO3D (200 grasps,
            ``benchmarks/results/ho3d_physics-antipode_r20`` against the earlier default's
            ``ho3d_physics_r20``) stable at 35 steps 49.5 % -> 62.0 %, at 1 s
            25.5 % -> 26.5 %, distinction 5.5 % -> 6.0 %, opposition 53.5 % -> 74.0 %, contact
            100 % -> 99.5 %.
        antipode_mode: which pad the antipode pull moves (``grip.antipode_term``): ``"both"``
            (the default: a finger pad to the thumb's antipode or the thumb to a finger pad's),
            ``"finger"`` (finger pads only) or ``"thumb"`` (the thumb only).
        rank_enclosure, rank_gravity_enclosure: added to the ranking score times how far the
            final hand's enclosure (``grip.enclosure``: over all escape directions; over those
            within 60 degrees of gravity) falls short of ``enclosure_margin``.
            All three are off by default. On 96 grasps of training objects
            (``benchmarks/results/enclosure_trial``), the pull (4) and both ranking terms (20,
            ``enclosure_config()``) took the MuJoCo 1 s hold from 21.9 % to 28.1 %, the
            six-direction rate from 8.3 % to 9.4 % and PyBullet's 1 s stable rate from 25.0 %
            to 34.4 % (a pull of 1 or 10 was worse than 4). On HO3D (200 grasps,
            ``benchmarks/results/ho3d_physics-enclosure_r20``) they did not help: stable at 1 s
            25.5 % -> 21.5 %, distinction 5.5 % -> 4.0 %, stable at 35 steps 49.5 % -> 50.0 %.
        rank_opposition_penalty: added to the ranking score of a candidate whose thumb pad does not
            oppose a finger pad (contact normals more than 90 degrees apart).
        rank_opposition_max_cos: the ranking's pads oppose when the cosine of their contact
            normals is below this (0: more than 90 degrees apart, the evaluation's definition;
            two faces of an edge pass that).
        rank_opposition_touch_m: the ranking's pads count within this distance of the surface
            (None: ``contact_dist_m``; 0 asks for penetration, the only contact the static-hand
            simulators push back on).
        rank_tray_penalty: added to the ranking score of a tray pose (palm centroid below the
            centre of mass, palm facing within 60 degrees of up).
        rank_directions: added to the ranking score times the mean force-closure QP energy of
            the final hand's contacts under gravity from ``assess.ranking_directions()`` (16
            directions over the sphere; ``assess.direction_energies``), so that a candidate that
            holds whichever way gravity turns ranks first. Off (0) by default: at 1 on 80 grasps
            of training objects (``benchmarks/results/rank_directions_physics_trial``) it changed
            16 choices, for the worse (stable at 1 s -3.8 +- 2.1, distinction -2.5 +- 1.8).
        w_attract, w_pene, w_fc, w_palm_only, w_thumb, w_prior, w_self_pene: loss weights.
            ``w_fc`` (force-closure energy) and ``w_palm_only`` (the same energy without the palm)
            are 0 by default: measured on 16 grasps of training shapes (cylinder, 5x8x12 cm box,
            YCB 002 and 065-a, seed 1, 150 steps), the held-solution Danskin term took the PyBullet
            stable rate at 35 steps from 94 % (off) to 38 % (w_fc 0.02, w_palm_only 0.01). The QP
            still ranks the candidates, gives the force maps and so the keypoints.
        mu: friction coefficient of the force-closure QP (the paper's 1).
        max_part_force_n: upper bound on each part's normal force in the QP, newtons.
        force_reg: Tikhonov weight on the QP's forces (makes the minimiser unique), 1/N^2 units.
        fc_every: re-solve the QP every this many steps (its solution is held fixed in between).
        nn_every: refresh the nearest hand vertices every this many steps.
        contact_dist_m: a hand part is in contact within this distance of the surface.
        mass_kg, gravity_mps2: the protocol's 1 kg and 9.81 m/s^2.
        hold_check: re-rank the candidates by a MuJoCo hold test (``synthesize.hold_checked_order``,
            the ``physics-checked`` method).
        hold_check_six: the hold test also runs the six axis gravity directions (the evaluation's
            six-direction test: say so beside any distinction figure of a method that uses it).
        hold_check_max: at most this many candidates are tested per returned grasp.
        hold_check_s: simulated seconds of the hold test under the request's gravity.
        hold_check_six_s: simulated seconds of each of the six directions (None: ``hold_check_s``).
        hold_check_long_s: when set, a candidate that held under the request's gravity is held
            again, from the start, this many seconds: at the same count of the six directions one
            that stays ranks first, and only one that stays ends the search. MuJoCo's 1 s hold is
            more lenient than PyBullet's (``benchmarks/results/hold_duration_trial``): a longer
            hold tells slow slides apart.
        hold_check_max_depth_mm: a tested candidate deeper than this (exact depth) ranks after
            the ones within it (the distinction test's limit, 5 mm).
        hold_check_rounds: at most this many pools: while fewer than ``n`` candidates of the
            pools so far held under the request's gravity (within that depth), a fresh pool of
            ``pool_size(n)`` is optimised and checked, and the ranking runs over all of them.
            Two rounds on training objects (``benchmarks/results/checked_rounds_trial``): PyBullet
            1 s holds +8 points, but most rescued grasps are tray poses (tray share 35 -> 48 %).
        close: after the optimisation, close every candidate's fingers in MuJoCo
            (``optimize.closing.close_hand``) before the ranking. Off: measured on 96 grasps of
            training objects it took the MuJoCo 1 s hold from 21.9 % to 20.8 % and the PyBullet
            1 s stable rate from 25.0 % to 29.2 % (``benchmarks/results/closing_trial``).
        close_depth_m: the closing's target depth (``ClosingConfig.target_depth_m``).
        close_cap_depth_m: the closing's cap (``ClosingConfig.cap_depth_m``; None: the target
            stops the whole finger beyond a part).
        close_fingers: the fingers that close (``ClosingConfig.fingers``).
    """

    candidates_per_grasp: int = 4
    candidate_pool_min: int = 0
    batch_size: int = 64
    steps: int = 200
    lr_rot: float = 1e-2
    lr_transl: float = 2e-3
    lr_pose: float = 3e-2
    start_offset_m: float = 0.015
    approach_shares: tuple[tuple[str, float], ...] = (("below", 0.2), ("side", 0.5), ("above", 0.3))
    local_radius_m: float = 0.05
    size_rule: bool = True
    spin_jitter_rad: float = 0.3
    span_rule: bool = False
    span_tries: int = 24
    span_slab_m: float = 0.03
    wrap_max_width_m: float = 0.085
    span_com_slack_m: float = 0.02
    span_pinch_share: float = 0.0
    span_pinch_type: str = "tripod"
    span_pinch_max_width_m: float = 0.075
    span_pinch_clearance_m: float = 0.015
    span_pinch_inset_m: float = 0.015
    squeeze_depth_m: float = 0.003
    squeeze_cap_m: float = 0.0045
    squeeze_start: float = 0.5
    w_oppose: float = 1.0
    w_cap: float = 100.0
    w_cover: float = 0.0
    w_antipode: float = 3.0
    antipode_mode: str = "both"
    rank_enclosure: float = 0.0
    rank_gravity_enclosure: float = 0.0
    enclosure_margin: float = 0.2
    rank_opposition_penalty: float = 10.0
    rank_opposition_max_cos: float = 0.0
    rank_opposition_touch_m: float | None = None
    rank_tray_penalty: float = 3.0
    rank_directions: float = 0.0
    w_attract: float = 1.0
    w_pene: float = 1.0
    w_fc: float = 0.0
    w_palm_only: float = 0.0
    w_thumb: float = 0.05
    w_prior: float = 0.02
    w_self_pene: float = 0.5
    mu: float = 1.0
    max_part_force_n: float = 20.0
    force_reg: float = 1e-4
    fc_every: int = 10
    nn_every: int = 20
    contact_dist_m: float = 0.005
    mass_kg: float = 1.0
    gravity_mps2: float = 9.81
    hold_check: bool = False
    hold_check_six: bool = True
    hold_check_max: int = 8
    hold_check_s: float = 1.0
    hold_check_six_s: float | None = None
    hold_check_long_s: float | None = None
    hold_check_max_depth_mm: float = 5.0
    hold_check_rounds: int = 1
    close: bool = False
    close_depth_m: float = 0.003
    close_cap_depth_m: float | None = None
    close_fingers: tuple[str, ...] = ("index", "middle", "ring", "pinky")

    def with_(self, **kw: object) -> SynthConfig:
        return replace(self, **kw)  # type: ignore[arg-type]

    def pool_size(self, n: int) -> int:
        """Candidates optimised for a request of ``n`` grasps:
        ``max(n, n * candidates_per_grasp, candidate_pool_min)``."""
        return max(n, n * self.candidates_per_grasp, self.candidate_pool_min)


CHECKED_CANDIDATES = 24
CHECKED_CANDIDATES_PER_GRASP = 6


def checked_config() -> SynthConfig:
    """The configuration of the ``physics-checked`` method: a pool of at least 24 candidates
    (6 per grasp beyond n = 4), each of them open to the MuJoCo hold test (1 s under the request's
    gravity, then the six axis directions) until enough have held.

    Why 24 for one grasp (training objects only, ``benchmarks/results/checked_candidates_trial``;
    48 grasps per set, one per object rotation): MuJoCo 1 s holds with 6 / 12 / 24 candidates
    56 / 67 / 81 % on set S and 27 / 40 / 65 % on set L; PyBullet 1 s 52 / 62.5 / 62.5 % and
    17 / 25 / 35 %. The cost is 1.8-2.5 times the seconds per grasp of 6 candidates, and on S the
    tray share rises (25 -> 35 %; L 38 % both). Why not 24 per grasp for larger requests: at n = 8
    that is 192 candidates and 7.6-8.1 s per grasp (``synthesize_speed_checked24.md``), against
    2.35-2.71 s for the shared pool of 48 (``synthesize_speed_pool.md``). The ``n`` best of the
    pool are returned: at n > 1 each grasp is picked from 6 candidates on average.
    """
    return SynthConfig(
        candidates_per_grasp=CHECKED_CANDIDATES_PER_GRASP,
        candidate_pool_min=CHECKED_CANDIDATES,
        hold_check=True,
        hold_check_six=True,
        hold_check_max=CHECKED_CANDIDATES,
    )


def enclosure_config() -> SynthConfig:
    """The default synthesizer with the enclosure terms on: the escape-cover pull (4) and both
    enclosures in the ranking (20); variant H of ``benchmarks/results/enclosure_trial``."""
    return SynthConfig(w_cover=4.0, rank_enclosure=20.0, rank_gravity_enclosure=20.0)


def v1_config() -> SynthConfig:
    """The first synthesizer's choices, as far as this configuration reaches them: palm from below
    (60 %) or the side-below, uniform grasp types with a random spin, no squeeze, no opposition
    term or ranking penalties (its HO3D run: ``benchmarks/results/ho3d_physics_v1_r20``). Not
    bit-identical: the nearest vertices are refreshed every 20 steps (was 10) and the ranking
    reads the exact penetration depth against the squeeze cap (was the grid's against 3 mm)."""
    return SynthConfig(
        approach_shares=(("below", 0.6), ("side_below", 0.4)),
        size_rule=False,
        squeeze_depth_m=0.0,
        w_cover=0.0,
        w_antipode=0.0,
        rank_enclosure=0.0,
        rank_gravity_enclosure=0.0,
        w_oppose=0.0,
        rank_opposition_penalty=0.0,
        rank_tray_penalty=0.0,
    )
