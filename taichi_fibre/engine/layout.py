"""Column layout of the engine's arrays, shared by the builder and the kernels.

The engine state lives in NumPy arrays handed to the kernels as Taichi
ndarrays (zero-copy on the CPU), so one compiled set of kernels serves any
batch size. Columns are named here once; nothing else hard-codes them.
"""

# --- balls -------------------------------------------------------------
# ball_table (T, 5): material and geometry with reciprocals for the law of
# motion, one row per distinct ball; ball_type (N,) is each ball's row
BP_MASS, BP_INERTIA, BP_RADIUS, BP_INV_MASS, BP_INV_INERTIA = range(5)
N_BALL_PROP = 5
# Loads are kept only for the balls that have them: ball_load (N,) is -1 for a
# free, unloaded ball, else its row in load_bc (K,) and load_ext (K, 4)
# load_bc: bit mask of prescribed degrees of freedom
BC_TRANSLATION, BC_ROTATION = 1, 2
# load_ext of vec3: prescribed velocity, prescribed spin, external force, external moment
EXT_VEL, EXT_SPIN, EXT_FORCE, EXT_MOMENT = 0, 1, 2, 3
N_EXT = 4

# --- parallel bonds ----------------------------------------------------
# A specimen's bond_prop (M, 14): stiffness products, section, rest length,
# section factors for the strength check, strengths. In a batch the first
# N_BOND_SHARED columns go to bond_table (one row per distinct bond, bond_type
# (M,) each bond's row) and the strengths, which may differ bond by bond, to
# bond_strength (M, 2).
(BD_KNA, BD_KSA, BD_KSJ, BD_KNI, BD_AREA, BD_INERTIA, BD_POLAR, BD_RADIUS,
 BD_LENGTH0, BD_INV_AREA, BD_R_OVER_I, BD_R_OVER_J, BD_SIGMA_C, BD_TAU_C) = range(14)
N_BOND_PROP = 14
N_BOND_SHARED = 12
SG_TENSION, SG_SHEAR = BD_SIGMA_C - N_BOND_SHARED, BD_TAU_C - N_BOND_SHARED
# history vectors (M, 3) of vec3: shear force, bending moment, last normal
BV_SHEAR, BV_BENDING, BV_NORMAL = 0, 1, 2
N_BOND_VEC = 3
# history scalars (M, 2): normal force (tension +), twisting moment
BS_NORMAL, BS_TWIST = 0, 1
N_BOND_SCAL = 2
# broken (M,): 0 intact, else the failure mode below
MODE_NONE, MODE_TENSION, MODE_SHEAR = 0, 1, 2

# --- ball-ball contacts (candidate pairs) --------------------------------
# con_table (V, 4), one row per distinct contact; con_type (C,) each pair's row:
# series normal stiffness [N/m], shear stiffness [N/m], friction,
# (ra + rb)^2 [m^2] (the pair touches below it)
CP_KN, CP_KS, CP_MU, CP_REACH2 = 0, 1, 2, 3
N_CONTACT_PROP = 4
# history vectors (C, 2) of vec3: shear force, last normal
CV_SHEAR, CV_NORMAL = 0, 1
N_CONTACT_VEC = 2
# A candidate pair that is also a bond is kept with the bond and handled in
# the bond loop: bond_contact (M,) is its con_table row (-1: none),
# bond_cshear (M,) of vec3 its shear force; its last normal is BV_NORMAL.

# --- fibres (one row per specimen in the batch) --------------------------
# integer columns
(FI_BALL0, FI_NBALL, FI_BOND0, FI_NBOND, FI_CON0, FI_NCON, FI_STOP, FI_STATUS,
 FI_STEP, FI_REC_EVERY, FI_REC_COUNT, FI_BROKEN_BOND, FI_BREAK_MODE,
 FI_BREAK_STEP, FI_PEAK_STEP, FI_STATIC_HITS, FI_MAX_STEPS, FI_N_BROKEN,
 FI_MEASURE, FI_NGRIP) = range(20)
N_FI = 20
# float columns. FF_TWIST: the last ball's rotation about the axis [rad], summed
# step by step. FF_TRAVEL: an upper bound of how far any ball moved since the
# contacts were last checked [m]; FF_CON_GAP: the smallest gap between the balls
# of a contact candidate then, less a margin [m] (0: check at the next step).
(FF_DT, FF_DAMPING, FF_TARGET_STRESS, FF_AREA, FF_LOAD_DROP, FF_STATIC_TOL,
 FF_EXT, FF_FORCE, FF_FORCE_FIXED, FF_PEAK_FORCE, FF_EXT_PEAK, FF_EXT_BREAK,
 FF_WORK, FF_WORK_PEAK, FF_EXT_TARGET, FF_PREV_MEASURE,
 FF_FORCE_FIXED_PEAK, FF_DIR_X, FF_DIR_Y, FF_DIR_Z, FF_TDIR_X, FF_TDIR_Y,
 FF_TDIR_Z, FF_X0_X, FF_X0_Y, FF_X0_Z, FF_KE0, FF_TWIST, FF_TRAVEL, FF_CON_GAP) = range(30)
N_FF = 30

# stop rules (FI_STOP)
STOP_NONE, STOP_FIRST_BREAK, STOP_TARGET_STRESS, STOP_LOAD_DROP, STOP_STATIC = range(5)
# status (FI_STATUS)
RUNNING, DONE, MAX_STEPS, DIVERGED = range(4)
# what the static rule watches (FI_MEASURE)
MEASURE_EXTENSION, MEASURE_TIP, MEASURE_TWIST = range(3)

# --- records (F, R, NREC) ----------------------------------------------
# (the time of a record is its step times the fibre's dt)
RC_STEP, RC_EXT, RC_FORCE, RC_FORCE_FIXED, RC_TIP, RC_TWIST, RC_KINETIC = range(7)
N_REC = 7
