"""Column layout of the engine's arrays: private to ``engine/``.

The engine state lives in NumPy arrays handed to the kernels as Taichi
ndarrays (zero-copy on the CPU), so one compiled set of kernels serves any
batch size. Columns are named here once, and each group's count is
generated with its names; outside ``engine/`` nothing indexes them: the
builder (``state.Batch``) takes named inputs and the readers
(``readout``) give named outputs.
"""


def _columns(prefix: str, names: str, count: str | None = None) -> None:
    """Define ``PREFIX_NAME = i`` for each name in order, and ``count`` (default ``N_PREFIX``) = how many."""
    cols = names.split()
    for i, name in enumerate(cols):
        globals()[f"{prefix}_{name}"] = i
    globals()[count or f"N_{prefix}"] = len(cols)


# --- balls -------------------------------------------------------------
# ball_table (T, N_BP): material and geometry with reciprocals for the law of
# motion, one row per distinct ball; ball_type (N,) is each ball's row
_columns("BP", "MASS INERTIA RADIUS INV_MASS INV_INERTIA")
# Loads are kept only for the balls that have them: ball_load (N,) is -1 for a
# free, unloaded ball, else its row in load_bc (K,) and load_ext (K, N_EXT)
# load_bc: bit mask of prescribed degrees of freedom
BC_TRANSLATION, BC_ROTATION = 1, 2
# load_ext of vec3: prescribed velocity, prescribed spin, external force, external moment, and the
# rates at which the force and the moment rise [N/s, N m/s]: the load at step s is
# FORCE + FORCE_RATE * min(s, FI_RAMP_END) * dt (the rates act only where they are non-zero)
_columns("EXT", "VEL SPIN FORCE MOMENT FORCE_RATE MOMENT_RATE")

# --- parallel bonds ----------------------------------------------------
# bond_table (distinct rows, N_BOND_SHARED), bond_type (M,) each bond's row:
# stiffness products, section, rest length, section factors for the strength
# check; bond_strength (M, N_SG): the strengths, which may differ bond by bond.
_columns("BD", "KNA KSA KSJ KNI AREA INERTIA POLAR RADIUS LENGTH0 INV_AREA R_OVER_I R_OVER_J", "N_BOND_SHARED")
_columns("SG", "TENSION SHEAR")
# history vectors (M, N_BV) of vec3: shear force, bending moment, last normal
_columns("BV", "SHEAR BENDING NORMAL")
# history scalars (M, N_BS): normal force (tension +), twisting moment
_columns("BS", "NORMAL TWIST")
# broken (M,): 0 intact, else the failure mode below
MODE_NONE, MODE_TENSION, MODE_SHEAR = 0, 1, 2

# --- ball-ball contacts ---------------------------------------------------
# Every ball has a contact type, ball_ctype (N,), local to its specimen: a row of
# the specimen's distinct (kn, ks, friction, radius). The specimen's pair laws are
# a block of con_table (sum of NCT^2 rows, N_CP) from row FI_CT0: the pair of
# types (ta, tb) is row CT0 + ta NCT + tb, with the series normal stiffness
# [N/m], the series shear stiffness [N/m], the friction (the smaller),
# (ra + rb)^2 [m^2] (the pair touches below it) and ra + rb [m].
_columns("CP", "KN KS MU REACH2 REACH")
# A bonded pair keeps its contact with the bond and is handled in the bond
# loop: bond_contact (M,) is its con_table row, bond_cshear (M,) of vec3 its
# shear force; its last normal is BV_NORMAL. The broad phase never lists a
# bonded pair: ball_partner0 (N + 1,) indexes each ball's bonded partners in
# partners (2M,).
# The other pairs: a Verlet list per specimen, rows CON0 .. CON0 + CON_CAP of
# con_balls (., 2), con_type (.,) its con_table row, con_vec (., N_CV) of vec3
# (shear force, last normal); NCON rows in use, ordered by their first ball.
# The list holds the pairs closer than ra + rb + SKIN and is rebuilt (in
# new_balls, new_vec, the history of a pair that stays carried over) when
# 2 TRAVEL reaches CON_GAP, the smallest gap of a pair left out. The rebuild
# sorts the balls into a hashed grid of cells of side CELL: grid_start (per
# specimen NHASH + 1 from HASH0), grid_balls (N,), ball_hash (N,). A list that
# would pass CON_CAP leaves the fibre where it is with CON_NEED set, for the
# batch to grow it.
_columns("CV", "SHEAR NORMAL")

# --- fibres (one row per specimen in the batch) --------------------------
# fi: integer columns. Topology; the stop rules (STOP_ON_BREAK, AFTER_BREAK steps
# later; the watch: a quantity crossing a level, then DONE or PAUSED; STATIC: a
# quantity at rest, from the step RAMP_END on; ENERGY_CHECK: the runaway bound of a
# pulled fibre); RAMP_END: the step from which ramped loads hold (-1: they rise to
# the end); DAMP_FROM: the step from which local damping acts; the state of the
# run; outcomes.
_columns("FI", "BALL0 NBALL BOND0 NBOND CON0 NCON CON_CAP CON_NEED CT0 NCT HASH0 NHASH N_CONTACTS STOP_AT NGRIP "
               "STOP_ON_BREAK AFTER_BREAK WATCH WATCH_SENSE WATCH_PEAK WATCH_THEN STATIC ENERGY_CHECK MAX_STEPS "
               "REC_EVERY RAMP_END DAMP_FROM "
               "STATUS STEP REC_COUNT REC_LAST STATIC_HITS "
               "BROKEN_BOND BREAK_MODE BREAK_STEP PEAK_STEP N_BROKEN")
# ff: float columns. Inputs; stop-rule memory; running measurements; outcomes.
# TWIST: the last ball's rotation about the axis [rad], summed step by step.
# TRAVEL: an upper bound of how far any ball moved since the contact list was
# last built [m]; CON_GAP: the smallest gap between the balls of a pair left
# out of it then, less a margin [m] (0: build it at the next step); CELL, SKIN:
# the broad phase's cell side and list margin [m]; FAR_GAP: the least gap of
# two balls in cells that are not neighbours [m].
# (FI) N_CONTACTS: the pairs touching at the last step; STOP_AT: the step at
# which the launch stops the fibre (``Batch.advance``).
# X0: the last ball's start [m]; SPAN: the fibre's start length, its first ball to its last [m] (the
# divergence bound's: a fibre that flies off must not carry its bound with it).
# EXT_CROSS: the extension where the watched quantity crossed its level
# (interpolated within the step).
# UNCOUNTED: the fibre's time step leaves its contacts out: a pair whose centres are
# closer than sqrt(UNCOUNTED) (ra + rb) stops it with status UNCOUNTED (-1: every contact
# is counted, nothing is watched).
_columns("FF", "DT DAMPING WATCH_LEVEL STATIC_TOL DIR_X DIR_Y DIR_Z TDIR_X TDIR_Y TDIR_Z X0_X X0_Y X0_Z SPAN "
               "PREV_MEASURE KE0 "
               "EXT FORCE FORCE_FIXED WORK TWIST TRAVEL CON_GAP CELL SKIN FAR_GAP "
               "PEAK_FORCE EXT_PEAK WORK_PEAK FORCE_FIXED_PEAK EXT_BREAK EXT_CROSS UNCOUNTED")

# quantities a stop rule watches (FI_WATCH, FI_STATIC); 0: none
Q_NONE, Q_EXTENSION, Q_FORCE, Q_TIP, Q_TWIST = range(5)
QUANTITIES = {"extension": Q_EXTENSION, "force": Q_FORCE, "tip": Q_TIP, "twist": Q_TWIST}
# status (FI_STATUS); also FI_WATCH_THEN (DONE or PAUSED)
# UNCOUNTED: a contact the time step left out touched (the runner runs the fibre again, every contact counted)
RUNNING, DONE, MAX_STEPS, DIVERGED, PAUSED, UNCOUNTED = range(6)
STATUS_NAMES = {RUNNING: "running", DONE: "done", MAX_STEPS: "max_steps", DIVERGED: "diverged", PAUSED: "paused",
                UNCOUNTED: "uncounted_contact"}
MODE_NAMES = {MODE_NONE: "none", MODE_TENSION: "tension", MODE_SHEAR: "shear"}

# --- records (F, R, N_RC) ----------------------------------------------
# (the time of a record is its step times the fibre's dt)
_columns("RC", "STEP EXT FORCE FORCE_FIXED TIP TWIST KINETIC CONTACTS")
RECORD_NAMES = ("step", "extension", "force", "reaction", "tip", "twist", "kinetic", "contacts")  # in RC order
