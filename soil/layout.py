"""Column indices of the flat state arrays shared by the kernels (compile-time constants).

Particle float array ``P`` (shape (N, NPF), float64) and int array ``Q`` (shape (N, NPI),
int64); the bond arrays; the parameter vector ``prm`` (float64) and the counters (int64).
"""

# particle floats
X, Y, VX, VY, W, TH, FX, FY, TQ, R, M, IM, II, XR, YR = range(15)
NPF = 15
# During the force evaluation VX, VY, W hold the half-step velocities (velocity Verlet);
# springs and dashpots both use them. (Dashpots on a predicted full-step velocity were
# tried: second-order damping, but the stable step of a damped spring fell by 20-40 %.)

# XR, YR: the particle's reference position, where it was when its neighbours were last
# searched (its grid cell is the reference position's; soil.step.rebuild)
# particle ints; MOVED: the particle's neighbours are to be searched again at the next
# pair-table update (soil.step.rebuild sets it, soil.pairs.update_pairs clears it)
AWAKE, QUIET, NB0, NBB, MOVED = range(5)
NPI = 5

# pair floats (SoilSim.pair_h, one row per slot of the pair table, see soil.pairs): the
# two contact histories (tangential spring displacement (m), rolling spring moment (N m)),
# then per-pair constants of the soil-soil law computed once when the pair enters the
# table: r_i + r_j, R*, r_i / (r_i + r_j), alpha sqrt(2 E* m*), alpha sqrt(8 G* m*),
# 4.5 E* mu_r^2 R*^2, 2 eta_r sqrt(I_r 4.5 E* mu_r^2 R*^2) (see pairs.set_pair_constants).
PH_T, PH_R, PC_RS, PC_RSTAR, PC_FI, PC_AN, PC_AT, PC_BR, PC_AR = range(9)
NPH = 9

# bond property floats (the last three derived: 1/A, R_B/I, r_i/(r_i + r_j))
(B_KN, B_KS, B_KB, B_CN, B_CS, B_CB, B_AREA, B_INER, B_RB, B_SIG, B_TAU, B_D0, B_TH0,
 B_IA, B_RBI, B_FI) = range(16)
NBP = 16
# bond state floats
BF_N, BF_S, BF_M = range(3)
NBF = 3
# bond status
BOND_INTACT, BOND_TENSION, BOND_SHEAR = 0, 1, 2
# transient status inside a parallel substep: broken, not yet counted (offset + mode)
BOND_JUST_OFFSET = 10

# tool segment floats: local end points, half thickness
S_AX, S_AY, S_BX, S_BY, S_HALF = range(5)
NSF = 5
# tool segment ints: tool index, has a predecessor / a successor on the same tool (the
# successor of segment s is s + 1), the vertex with the successor is a shallow bend
# (soil.tools.SMOOTH_BEND_DEG: one smooth face, a particle facing both takes one contact)
S_TOOL, S_PRED, S_SUCC, S_SMOOTH = range(4)
NSI = 4
# segment world state at the current substep
SW_AX, SW_AY, SW_BX, SW_BY, SW_OX, SW_OY, SW_VX, SW_VY, SW_W = range(9)
NSW = 9

# parameter vector
(
    P_GX,
    P_GY,
    P_E_SS,
    P_G_SS,
    P_MU_SS,
    P_MUR_SS,
    P_AL_SS,
    P_E_ST,
    P_G_ST,
    P_MU_ST,
    P_MUR_ST,
    P_AL_ST,
    P_ETA_R,
    P_SKIN,
    P_RMAX,
    P_BIN_L,
    P_FLOOR,
    P_WALL_L,
    P_WALL_R,
    P_WALL_F,
    P_GX0,
    P_GY0,
    P_GCS,
    P_GNX,
    P_GNY,
    P_LDAMP,
    P_SLEEP,
    P_V_SLEEP,
    P_V_WAKE,
    P_D_SLEEP,
    P_D_WAKE,
    P_Q_SLEEP,
    P_SLEEP_EVERY,
    P_RETIRE_X0,
    P_RETIRE_X1,
    P_RESEARCH,
) = range(36)
NPRM = 36
# P_RESEARCH: at a pair-table update, the awake particles farther than this from their
# reference position are searched again (m; the others keep theirs, see soil.step.rebuild)

# counters
(
    C_NPAIR,
    C_NREBUILD,
    C_BREAK_T,
    C_BREAK_S,
    C_ERR,
    C_NACT_P,
    C_NACT_PAIR,
    C_NACT_BOND,
    C_STEP,
    C_REFRESH,
    C_LATE_WAKE,
    C_NWAKE,
    C_NSLEEP,
    C_BREAK_SIDE,
    C_RETIRED,
    C_MAXROW,
    C_MAXREV,
    C_NSEARCH,
) = range(18)
NCNT = 18
# C_NSEARCH: particles whose neighbours were searched (soil.pairs.update_pairs), all updates
# C_MAXROW, C_MAXREV: the longest pair-table row and reverse index written so far
# (soil.pairs.update_pairs; SoilSim grows the table before they can overflow)

# side-restraint floats per particle (SoilSim.side; see soil.step.side_forces): anchor
# position, spring stiffness (N/m), dashpot (N s/m), failure displacement (m), 1 = intact
SD_X0, SD_Y0, SD_K, SD_C, SD_DF, SD_ON = range(6)
NSD = 6

ERR_PAIR_CAPACITY = 1
ERR_NONFINITE = 2
ERR_CELL_CROWDED = 3
