"""Every command's options (:class:`~rover_pin.commands.options.Option`), in the order the help lists them.

The command line builds its parsers from :data:`COMMANDS`; the service its schemas, its validation and its job
command lines. An option that names a file or a folder is ``file=True``: the service never takes it from a body.
"""

from __future__ import annotations

from .options import Command, flag, option, positional

JSON = flag("--json", "print the JSON contract instead of a table", api=False)
URDF = positional("urdf", "rover URDF (REP 103: x forward, y left, z up), or a shipped rover's name (see 'rover-pin "
                  "rovers'); an existing path wins", file=True)


def model_options(lock_passive: bool = True) -> list:
    """The options that say how a URDF becomes a rover (every command that loads one)."""
    out = [
        URDF,
        option("--wheel", kind="wheel_size", repeat=True, metavar="JOINT=RADIUS[,WIDTH]",
               help="take JOINT as a wheel of this radius (and width) [m], whatever its shapes; repeatable"),
        option("--forward", choices=("+x", "-x", "+y", "-y"), default="+x",
               help="the chassis axis that points forward in the URDF (default +x, REP 103); the model is turned "
                    "about z so that the analysis is in REP 103's frame"),
        option("--package-dir", kind="package_dir", repeat=True, metavar="NAME=DIR", file=True,
               help="folder of package NAME for package:// mesh names (ROS_PACKAGE_PATH is searched too)"),
    ]
    if lock_passive:
        out.append(flag("--lock-passive", "lock passive joints about ±y (arms, legs) at zero; by default they are "
                        "free rockers/bogies"))
    return out + [
        option("--hold", repeat=True, metavar="PATTERN[=DEG]",
               help="hold the joints whose names match PATTERN (a glob) at DEG [deg] (default 0), as an actuator "
                    "does; joints named in a <transmission> or <ros2_control> block are held anyway; repeatable"),
        option("--free", dest="free_joints", repeat=True, metavar="PATTERN",
               help="make the held joints whose names match PATTERN (a glob) passive again, and let the wheels "
                    "it matches roll free (undriven: no drive, no brake); repeatable"),
        option("--differential", kind="joint_pair", metavar="LEFT,RIGHT",
               help="couple two passive joints (rockers) so that their rotations about the chassis's lateral axis "
                    "are equal and opposite, as a differential bar does (signs from the joints' axes)"),
        option("--couple", kind="coupling", repeat=True, metavar="JOINT=LEADER[,MULTIPLIER]",
               help="q_JOINT = MULTIPLIER · q_LEADER (default 1), as a <mimic> would; repeatable"),
    ]


def pose_options(section: str) -> list:
    """--heading, --y, --heightmap and --steer: where the 3-D rover stands (analyze, view and simulate)."""
    return [
        option("--heading", kind="float", metavar="DEG", section=section,
               help="yaw of the chassis x axis from world +x about +z [deg]; on --slope, 0 drives straight uphill "
                    "and 90 traverses with the left side downhill (default 0)"),
        option("--y", kind="float", default=0.0, metavar="M", section=section, help="chassis origin y [m] (default 0)"),
        option("--heightmap", metavar="FILE", section=section, file=True,
               help="terrain heights: .npz with x_m (nx), y_m (ny), z_m (ny x nx), or a CSV x_m,y_m,z_m on a "
                    "regular grid"),
        option("--steer", kind="steer", default={}, metavar="JOINT=DEG,...", section=section,
               help="hold steering joints (revolute about z with a wheel below) at these angles [deg]"),
    ]


ANALYSIS_3D = "3-D analysis (with --3d; see the README's 3-D conventions)"


def options_3d() -> list:
    s = ANALYSIS_3D
    return [
        flag("--3d", "the 3-D analysis: free-flyer chassis, three reactions per wheel (longitudinal, lateral, "
             "normal), equal-stiffness resolution of what the rigid model does not determine", dest="three_d",
             section=s),
        *pose_options(s),
        option("--yaw", kind="float", metavar="DEG", section=s, help="the same as --heading [deg]"),
        option("--stiffness", kind="float_list", metavar="k1,k2,...", section=s,
               help="relative contact stiffness per wheel, front to rear (default equal)"),
        option("--curvature", kind="float", metavar="PER_M", section=s,
               help="steady turn of this path curvature [1/m] (> 0 left) at --speed: steering angles that put every "
                    "wheel on one centre of rotation, centripetal reactions and load transfer"),
    ]


def terrain_profile(help: str) -> object:
    return option("--terrain-profile", "--profile", dest="profile", metavar="FILE", deprecated=True,
                  group="terrain", file=True, help=help)


SLOPE = option("--slope", kind="float", metavar="DEG", group="terrain", help="constant slope [deg], > 0 uphill")
IGNORE_MIMIC = flag("--ignore-mimic", "drive <mimic>-coupled wheels independently (needed where coupled wheels "
                    "would have to slip)")
ALPHA = option("--alpha", kind="float", metavar="A", group="split",
               help="two-axle torque split T_rear = A · T_front [-] (Eq. 26)")
SPLIT = option("--split", kind="float_list", metavar="a,b,...", group="split",
               help="torque ratios per wheel (front to rear) or per axle (default: equal per wheel)")

ANALYZE = Command(
    "analyze", "observative reactions of a URDF rover (no soil parameters needed)",
    "Impose no slip and no penetration at every wheel and report the reactions the terrain must supply (KKT solve "
    "through Pinocchio). Give the required forward acceleration (--accel, Eq. 18 of the paper) or the total drive "
    "torque (--torque, Eq. 13). Signs: tangential > 0 when the ground pushes the wheel forward along the terrain; "
    "normal > 0 when it pushes the wheel out of the ground; drive torque about the wheel joint's URDF axis.",
    (*model_options(),
     option("--accel", kind="float", metavar="M_S2", group="mode",
            help="forward acceleration of the COM along the terrain [m/s^2] (default 0)"),
     option("--torque", kind="float", metavar="N_M", group="mode", help="total drive torque [N·m], forward > 0"),
     ALPHA, SPLIT,
     option("--speed", kind="float", default=0.0, metavar="M_S", help="forward speed [m/s] (default 0)"),
     SLOPE, terrain_profile("terrain height profile CSV with columns x_m,z_m (--profile: deprecated alias)"),
     option("--x", kind="float", default=0.0, metavar="M", help="abscissa of the chassis [m]"),
     option("--drawbar", kind="float", metavar="N",
            help="a horizontal load pulling the chassis back (toward -x) [N], as simulate's --drawbar"),
     option("--drawbar-height", kind="float", metavar="M",
            help="height of the drawbar's point above the ground, below the chassis origin [m] (default: the "
                 "chassis origin, the point simulate uses)"),
     IGNORE_MIMIC,
     option("--com-shift", kind="float", metavar="M",
            help="move the chassis COM along the chassis (URDF) x axis first [m] (> 0 forward): a payload placed "
                 "elsewhere, as 'study com' does"),
     flag("--indicators", "also list every indicator in the table"),
     option("--mu", kind="positive_float", metavar="MU",
            help="with --3d: friction coefficient of the soil [-]; the reactions must lie in every wheel's friction "
                 "cone (|tangential| <= MU normal): the undetermined components are chosen within the cones, and "
                 "where no choice is, the rover slides (refused, naming the wheels)"),
     option("--soil", metavar="SOIL",
            help="with --3d: resolve what the rigid model leaves open by each wheel's static pressure-sinkage "
                 "stiffness on this soil (a library name or TOML) instead of equal stiffness, and report each "
                 "wheel's static sinkage [m]"),
     flag("--allow-moving", "report a rover whose mechanism can move (the chassis or a passive joint the wheels do "
          "not hold, at rest or once its own torque split lifts wheels) instead of refusing it: the reactions are "
          "then those of the motion's first instant, flagged"),
     *options_3d(), JSON))

STABILITY = Command(
    "stability", "static stability envelope: the largest slope per heading before a wheel lifts or slips",
    "For each heading (the rover's yaw relative to the uphill direction: 0 faces uphill, 90 has the left side "
    "downhill), the largest slope of a plane before a wheel's normal reaction reaches zero, from the 3-D "
    "observative model at rest; with --mu, also where the required friction ratio exceeds MU. With --plot, draws "
    "the envelope as a polar figure.",
    (*model_options(),
     option("--headings", default="0:360:73", metavar="A:B:N",
            help="headings [deg]: N values from A to B (default 0:360:73, every 5 deg)"),
     option("--mu", kind="float", metavar="MU", help="friction coefficient of the soil [-]"),
     option("--stiffness", kind="float_list", metavar="k1,k2,...",
            help="relative contact stiffness per wheel (default equal)"),
     option("--plot", metavar="FILE", file=True,
            help="write the polar figure to FILE (.png, .svg or .pdf); no figure without it"),
     JSON))

ROVERS = Command(
    "rovers", "list the shipped rovers (usable by name, e.g. 'rover-pin analyze juno')",
    "Lists the rovers that ship with rover-pin as package data, with their mass, wheel count and source. Their "
    "names work wherever a URDF path is accepted; a path that exists wins over a name.",
    (flag("--json", "print a JSON list instead of a table", api=False),))


def slip_sinkage_options() -> list:
    """--slip-sinkage and --n1: the soil's slip-sinkage model, for this call (wheel, fit, validate)."""
    return [
        option("--slip-sinkage", choices=("none", "lyasko", "ding"),
               help="how sinkage grows with slip under a load: none (the paper's model), lyasko (Lyasko 2010, z = "
                    "z0 (1 + i) / (1 - 0.5 i)) or ding (Ding et al. 2011, n = n0 + n1 i) (default: the soil's own, "
                    "'none' for the library soils)"),
        option("--n1", kind="float", metavar="N1",
               help="Ding's slip coefficient of the sinkage exponent [-] (with --slip-sinkage ding)"),
    ]


SOIL = option("--soil", required=True, help="library soil name (see 'rover-pin soils') or a TOML file")
STRESS_MODEL = option("--model", choices=("bekker", "wong-reece"), default="bekker", help="stress model")

WHEEL = Command(
    "wheel", "single rigid wheel on soft soil: sinkage, drawbar pull, torque against slip",
    "Bekker (the paper's Eqs. 7-12) or Wong-Reece forces on a rigid wheel. Give the vertical load (the static "
    "sinkage is solved for) or the sinkage. Slip > 0 drives (i = (r w - v) / r w), slip < 0 skids (i = (r w - v) / "
    "v). Forces: compaction resistance Rc, traction Ft, normal Fn, drawbar pull DP = Ft - Rc [N], resisting torque "
    "Tr [N·m].",
    (SOIL,
     option("--radius", required=True, kind="float", metavar="R", help="wheel radius [m]"),
     option("--width", required=True, kind="float", metavar="B", help="wheel width [m]"),
     option("--load", kind="float", metavar="W", group="given", group_required=True, help="vertical load [N]"),
     option("--sinkage", kind="float", metavar="Z", group="given", group_required=True,
            help="sinkage [m], 0 <= Z < R"),
     option("--slip", kind="float", default=0.2, metavar="I", group="slips", help="slip in [-1, 1] (default 0.2)"),
     option("--slip-range", kind="slip_range", metavar="START:STOP:COUNT", group="slips", help="a slip curve"),
     option("--slip-angle", kind="float", metavar="DEG", group="angles",
            help="slip angle beta = atan2(v_lateral, v_forward) [deg] in [-90, 90] (> 0 sliding left): adds the "
                 "lateral force Fy (Ishigami 2007: lateral shear and side-wall bulldozing)"),
     option("--slip-angle-range", kind="angle_range", metavar="START:STOP:COUNT", group="angles",
            help="a lateral-force curve over the slip angle [deg], at each slip of --slip-range (default slips 0, "
                 "0.1, 0.2, 0.4); with --plot, Fy against beta, one line per slip"),
     flag("--no-bulldozing", "with a slip angle: leave out side-wall bulldozing"),
     STRESS_MODEL, *slip_sinkage_options(),
     option("--lug-height", kind="float", default=0.0, metavar="M",
            help="grouser height beyond the rim radius --radius [m] (default 0: a smooth wheel); the soil shears "
                 "at r + lambda h, lambda = the soil's lug_shear_fraction (default 1: the lug tips)"),
     option("--lug-count", kind="int", metavar="N",
            help="number of grousers: reports how many the contact arc spans (the model needs one or more)"),
     option("--lugs", metavar="HEIGHT,COUNT",
            help="grousers as one option: --lugs 0.01,16 is --lug-height 0.01 --lug-count 16"),
     option("--prior-pass", kind="float", metavar="LOAD_N",
            help="multi-pass: a leading wheel of the same size, at this vertical load [N] and the same slip, ran "
                 "ahead in the same track; this wheel runs in its rut (the soil's reload_modulus_Pa_m, its shear "
                 "memory) [needs --load]"),
     option("--passes", kind="int", default=1, metavar="N",
            help="multi-pass: this wheel passes N times in its own track (after --prior-pass if given) and the "
                 "last pass is reported [needs --load]"),
     option("--plot", metavar="FILE", file=True,
            help="with --slip-range: draw DP, Tr and z against slip; with --slip-angle-range: Fy against the slip "
                 "angle (.png or .svg)"),
     JSON))

SOILS = Command("soils", "list the built-in soil library",
                "The built-in soils with their parameters and sources (SI units).",
                (flag("--json", "print the library as JSON", api=False),))

FIT = Command(
    "fit", "identify soil parameters from single-wheel testbed data (DP, sinkage, torque against slip)",
    "Weighted nonlinear least squares (scipy least_squares, physical bounds, a seeded multistart) of the "
    "rigid-wheel model to measured drawbar pull, sinkage and torque. Each quantity's residuals are divided by the "
    "spread of its measured values. Prints each parameter with its 95 % interval from the Jacobian, flags those "
    "the data cannot identify, and the RMS error per quantity. The CSV header is radius_m,width_m,load_N,slip,"
    "drawbar_pull_N,sinkage_m,torque_Nm[,lug_height_m,lug_count] (blank cells: not measured; '#' lines: the "
    "source). By default (--model auto) it fits each stress model with each slip-sinkage option and keeps the one "
    "with the lowest leave-one-slip-out cross-validated error, printing the candidates.",
    (positional("data", "measurement CSV", file=True),
     option("--start", default="lunar-nominal", file=True,
            help="start soil (library name or TOML): the fixed parameters keep its values"),
     option("--model", choices=("auto", "bekker", "wong-reece"), default="auto",
            help="stress model; auto fits bekker and wong-reece, each with every --slip-sinkage option (or the one "
                 "given), and picks by leave-one-slip-out cross-validation"),
     *slip_sinkage_options(),
     option("--free", metavar="NAMES",
            help="parameters to fit, from c,phi,K,n,kc,kphi,n1,c1,c2,lug (default: c,phi,K,n,kphi; kc too with two "
                 "or more wheel widths; n1 with ding; c1,c2 with wong-reece; lug, the grousers' shear fraction of "
                 "their height, only when named)"),
     option("--starts", kind="positive_int", default=5,
            help="starts of the multistart (the start soil and seeded random ones)"),
     option("--holdout", kind="positive_int", metavar="K",
            help="hold back every K-th point (the K-th, 2K-th, ...) from the fit and validate on them"),
     option("--out", metavar="SOIL.toml", file=True, help="write the fitted soil as TOML"),
     option("--plot", metavar="FILE", file=True, help="measured points against fitted curves (.png, .svg or .pdf)"),
     flag("--json", "print the JSON contract instead of tables", api=False)),
    epilog="example: rover-pin fit tests/data/wang2016_kls1_smooth.csv --slip-sinkage ding --out fitted.toml "
           "--plot fit.png",
    formatter="defaults")

VALIDATE = Command(
    "validate", "compare a soil's predictions with single-wheel testbed data",
    "Predict every measured point (the sinkage under the load at the slip, then DP and torque) and report the "
    "errors: RMS, mean bias and largest error per quantity, and a table per point.",
    (positional("data", "measurement CSV (the header of 'rover-pin fit')", file=True),
     option("--soil", required=True, help="library soil name or a TOML file (e.g. from 'rover-pin fit')"),
     option("--model", choices=("bekker", "wong-reece"),
            help="stress model (default: the one the soil was fitted with, its stress_model; else bekker)"),
     *slip_sinkage_options(),
     option("--plot", metavar="FILE", file=True, help="measured points against the model's curves"),
     flag("--json", "print the JSON contract instead of tables", api=False)),
    epilog="example: rover-pin validate tests/data/wang2016_kls1_smooth.csv --soil fitted.toml",
    formatter="defaults")

SIMULATION_3D = "3-D simulation (with --3d; see the README's 3-D conventions)"

SIMULATE = Command(
    "simulate", "predictive forward dynamics on soft soil (Pinocchio + terramechanics)",
    "Start the rover at rest in its static sinkage, drive it (by default the paper's torque trapezoid: 0 until 1 s, "
    "up to 11 N·m at 2 s, held 10 s, down to 0 over 1 s, split by alpha), and integrate with LSODA. Writes a run "
    "file (.npz) and prints a summary over the constant-acceleration window, beside the observative reactions at "
    "the mean acceleration. Exit status 3 if the run fails (a wheel sinks to its radius, the rover tips, the "
    "integrator fails); what was computed is written and flagged partial.",
    (*model_options(), SOIL,
     option("--alpha", kind="float", metavar="A", group="split", help="torque split T_rear = A · T_front [-] (Eq. 26)"),
     option("--split", kind="float_list", metavar="a,b,...", group="split",
                   help="torque ratios per wheel or per axle"),
     option("--peak", kind="float", default=11.0, metavar="N_M", group="drive",
            help="peak total torque of the trapezoid [N·m] (default 11)"),
     option("--torque-profile", "--profile", dest="profile", metavar="FILE", deprecated=True, group="drive",
            file=True, help="torque profile CSV (--profile: deprecated alias): t_s,T_Nm (total) or t_s and one "
                            "column per wheel (front to rear) [N·m]"),
     option("--wheel-speed", "--speed-control", dest="speed_control", kind="float", metavar="RAD_S",
            deprecated=True, group="drive",
            help="hold every wheel at this angular velocity [rad/s] (reached over 1 s from t = 1 s; "
                 "--speed-control: deprecated alias)"),
     option("--drawbar", kind="float", default=0.0, metavar="N",
            help="with --wheel-speed: horizontal load pulling the chassis back [N]"),
     SLOPE,
     option("--terrain-profile", metavar="FILE", group="terrain", file=True,
            help="terrain height profile CSV x_m,z_m"),
     option("--model", choices=("bekker", "wong-reece"), default="bekker", help="terramechanics model"),
     option("--lugs", kind="lugs", repeat=True, metavar="[JOINT=]HEIGHT,COUNT",
            help="grousers: lug height beyond the rim [m] and count, on every wheel (0.01,16) or on one wheel "
                 "(JOINT=0.01,16; repeatable, a joint's own entry wins); the soil shears at r + lambda h "
                 "(the soil's lug_shear_fraction)"),
     flag("--multi-pass", "run the wheels that follow others in the same track (Juno's rear wheels, a "
          "rocker-bogie's middle and rear ones) in the ruts of the wheels ahead (the soil's reload_modulus_Pa_m); "
          "default: every wheel on virgin soil, the paper's model"),
     option("--damping-ratio", kind="float", default=1.0, metavar="ZETA",
            help="damping ratio of each wheel's vertical soil mode [-] (c_z; default 1, near-critical)"),
     option("--duration", kind="float", metavar="S",
            help="simulated time [s] (default 13 s for torque drives, 10 s with --wheel-speed)"),
     option("--rtol", kind="positive_float", default=1e-3, help="integrator relative tolerance [-] (default 1e-3)"),
     option("--rate", kind="positive_float", default=50.0, metavar="HZ",
            help="output samples per second [Hz] (default 50)"),
     option("--window", kind="window", metavar="T0:T1", help="summary window [s] (default: detected)"),
     option("--x", kind="float", default=0.0, metavar="M", help="starting abscissa of the chassis [m]"),
     option("--out", required=True, metavar="RUN.npz", file=True, help="run file to write"),
     flag("--csv", "also write the series as CSV next to the run file (RUN.csv: named columns with units, e.g. t_s, "
          "x_m, pitch_rad, JOINT_slip, JOINT_Ft_N; see the README)", api=False),
     flag("--mat", "also write the same columns as a MATLAB file next to the run file (RUN.mat: data, columns, "
          "series.NAME, meta_json)", api=False),
     flag("--json", "print the JSON summary contract instead of a table", api=False),
     flag("--3d", "free-flyer chassis, lateral soil forces (Ishigami 2007) and side-wall bulldozing, on --slope "
          "(with --heading) or --heightmap; the summary adds drift and yaw", dest="three_d", section=SIMULATION_3D),
     *pose_options(SIMULATION_3D),
     option("--skid-steer", kind="float_list", metavar="LEFT,RIGHT", section=SIMULATION_3D,
            help="speed-control the left and the right wheels at these speeds [rad/s] (reached over 1 s from t = "
                 "1 s)"),
     option("--yaw-rate", kind="float", metavar="DEG_S", section=SIMULATION_3D,
            help="skid-steer for this yaw rate [deg/s] (> 0 counter-clockwise seen from above) about --wheel-speed's "
                 "mean wheel speed (default 0: turn in place), by the no-slip conversion; the run reports the yaw "
                 "rate the soil allows"),
     option("--steer-profile", kind="path", metavar="FILE", section=SIMULATION_3D, file=True,
            help="steering angles against time: a CSV with the header t_s,JOINT_deg,... (knots joined by a "
                 "shape-preserving cubic, held outside them; unlisted steering joints stay at 0)"),
     flag("--no-bulldozing", "leave out the side-wall bulldozing force", section=SIMULATION_3D)))

RUN = positional("run", "run file (.npz) from 'rover-pin simulate'", file=True)

SUMMARY = Command(
    "summary", "the summary of a saved run file, over its window or another one; CSV and MATLAB export",
    "Prints the summary stored with a run file (the table of 'rover-pin simulate', or its JSON contract with "
    "--json). With --window the predictive means are recomputed over that window from the stored series; the "
    "observative reactions, which need the live model, are then left out.",
    (RUN,
     option("--window", kind="window", metavar="T0:T1", help="summary window [s] (default: the run's own)"),
     option("--csv", metavar="FILE", file=True, help="also write the series as CSV with named columns"),
     option("--mat", metavar="FILE", file=True, help="also write the series as a MATLAB .mat file"),
     flag("--json", "print the JSON summary contract instead of a table", api=False)),
    epilog="example: rover-pin summary run.npz --window 4:10 --csv run.csv --mat run.mat", formatter="manual")

PLOT = Command(
    "plot", "draw a run file's time series (speed, slip, sinkage, forces, torques per wheel)",
    "Draws the time series of a 'rover-pin simulate' run file: forward speed, slip, sinkage, F_t - R_c and F_n per "
    "wheel, and the drive and soil resisting torques, with the summary window shaded. Wheels whose curves coincide "
    "are drawn once, as 'front (x2)'.",
    (RUN,
     option("--out", metavar="FILE", file=True,
            help="figure to write: .png (200 dpi), .svg or .pdf (default: RUN.png next to the run file)")),
    epilog="example: rover-pin plot run.npz --out run.pdf", formatter="manual")

STUDY_SUMMARY = "parametric studies of the paper (alpha, radius, com, soil, juno) and Monte Carlo sweeps"
STUDY_DESCRIPTION = (
    "Each point runs the predictive simulation and the observative solve at the same (mean) acceleration. Writes "
    "CSV, JSON and a PNG/SVG figure to --out. Finished points are cached on disk: an interrupted study resumes and "
    "a rerun reuses them. 'rover-pin study KIND --help' shows each study's own options.")
STUDY_EPILOG = "example: rover-pin study alpha urdf/rover2d.urdf --values 0:2:9"

STUDIES = {
    # kind: (help, description, example)
    "alpha": ("torque split alpha = T_rear / T_front (the paper's Figs. 3 and 4)",
              "For each torque split alpha, the predictive run of the paper's manoeuvre and the observative "
              "reactions at its mean acceleration: net tangential force per wheel and slip against alpha.",
              "rover-pin study alpha urdf/rover2d.urdf --values 0:2:9 --soils dry-sand,lunar-nominal"),
    "radius": ("wheel radius (the paper's Fig. 5)",
               "The wheel radius of every wheel is changed in the URDF (visuals and collisions too), and each point "
               "runs the paper's manoeuvre.",
               "rover-pin study radius urdf/rover2d.urdf --values 0.1:0.25:7"),
    "com": ("chassis COM shift along x (the paper's Figs. 6 and 7)",
            "The chassis centre of mass is moved along x; each point runs the trapezoid (or a speed drive) and reports "
            "the loads and the net tangential forces; the COM shift of equal normal loads is marked.",
            "rover-pin study com urdf/rover2d.urdf --condition equal-slip --slips 0.05,0.1,0.2,0.4"),
    "soil": ("a soil field against alpha (the paper's Fig. 4 over soils)",
             "Varies one soil field (kphi by default) and, for each value, sweeps alpha.",
             "rover-pin study soil urdf/rover2d.urdf --field kphi_N_m_n2 --values 4e5:1.6e6:3 --alphas 0:2:5"),
    "juno": ("Juno configurations A and B against the paper's measured drawbar pull",
             "Runs the shipped Juno A and B (or URDF and its _b twin) at equal input power or equal slip and compares "
             "the drawbar pull with the paper's measurements.",
             "rover-pin study juno --condition equal-slip"),
    "montecarlo": ("sampled soils: the spread of the predictive results and their rank correlation with the "
                   "observative indicator",
                   "Samples soils uniformly in the ranges of --soil-ranges ([ranges] field = [low, high] in TOML), "
                   "runs the paper's manoeuvre on each, and reports the statistics.",
                   "rover-pin study montecarlo urdf/rover2d.urdf --samples 200"),
    "traverse": ("3-D cross-slope drift against the observative indicators",
                 "Drives the rover across slopes (heading 90 deg: left side downhill) at constant wheel speed, "
                 "and compares the drift per metre with the observative downhill load share and lateral friction "
                 "ratio.",
                 "rover-pin study traverse urdf/juno.urdf --cross-slopes 0:20:5"),
}


def study_options(kind: str) -> list:
    """The options of one study: its parameter, its drive and soil, then how it runs."""
    if kind == "juno":
        out = [positional("urdf", "Juno A's URDF; its twin URDF_b.urdf is B (default: the shipped juno and juno_b)",
                          metavar="URDF", optional_positional=True, file=True)]
    else:  # the rover read as analyze reads it: its options, but the URDF positional of its own
        out = [positional("urdf", "rover URDF (a file or a shipped rover's name)", metavar="URDF", file=True),
               *model_options()[1:]]
    values = {"alpha": ("alpha values [-]", "0:2:15"), "radius": ("wheel radii [m]", "0.1:0.25:7"),
              "com": ("COM shifts along x [m] (> 0 forward)", "-0.1:0.1:7"),
              "soil": ("values of --field, in its unit", None), "traverse": ("cross-slopes [deg]", "0:20:9")}
    if kind in values:
        what, default = values[kind]
        names = ("--values", "--cross-slopes") if kind == "traverse" else ("--values",)
        shown = "0.5, 1 and 2 times the soil's own value" if default is None else default
        out.append(option(*names, dest="values", default=default, metavar="START:STOP:COUNT",
                          help=f"{what}, COUNT points from START to STOP (default {shown}); negative values as they "
                               "are, e.g. --values -0.3:0.3:7"))
    soil_default = "dry-sand" if kind in ("juno", "traverse") else "paper-table1"
    out.append(option("--soil", default=soil_default,
                      help="soil: a library name (see 'rover-pin soils') or a TOML file"))
    if kind == "alpha":
        out.append(option("--soils", metavar="A,B,...", help="repeat the study on these soils too (Fig. 4)"))
    if kind == "soil":
        out += [option("--field", default="kphi_N_m_n2", help="the soil field to vary"),
                option("--alphas", default="0:2:5", metavar="START:STOP:COUNT", help="alpha values at each soil")]
    if kind in ("com", "traverse"):
        out.append(option("--wheel-speed", "--speed-control", dest="speed_control", kind="float",
                          default=0.5 if kind == "traverse" else None, metavar="RAD_S", deprecated=True,
                          help="drive every wheel at this angular velocity [rad/s]" + (
                              " instead of the torque trapezoid" if kind == "com" else "")))
    if kind == "com":
        out += [option("--drawbar", kind="float", default=0.0, metavar="N",
                       help="with --wheel-speed: horizontal load pulling the chassis back [N]"),
                option("--condition", choices=("drive", "equal-slip"), default="drive",
                       help="drive: simulate the trapezoid (or --wheel-speed) at each shift; equal-slip: the paper's "
                            "Fig. 7, every wheel at each common slip of --slips under its static load, and the sum "
                            "of their drawbar pulls (no simulation)"),
                option("--slips", kind="float_list", default=[0.05, 0.1, 0.2, 0.4], metavar="I,I,...",
                       help="with --condition equal-slip: the common slips [-]")]
    if kind == "juno":
        out.append(option("--condition", choices=("equal-power", "equal-slip"), default="equal-power",
                          help="compare A and B at equal input power (the paper's runs) or at equal slip"))
        out.append(flag("--no-multi-pass", help="every wheel on virgin soil (the paper's model): the rear wheels do "
                        "not run in the front wheels' ruts; the gains of both are reported either way"))
    if kind == "montecarlo":
        from ..studies.montecarlo import DEFAULT_RANGES

        shown = ", ".join(f"{k} {lo:g}..{hi:g}" for k, (lo, hi) in DEFAULT_RANGES.items())
        out += [option("--samples", kind="positive_int", default=20, help="number of soil samples"),
                option("--soil-ranges", metavar="FILE", file=True,
                       help=f"TOML with [ranges] field = [low, high], sampled uniformly (default: {shown}; the "
                            "library's loose sands and lunar simulants)"),
                option("--seed", kind="int", default=0, help="random seed of the samples")]
    if kind != "juno":
        out += [option("--duration", kind="positive_float", metavar="S", help=(
                    "simulated time per point [s] (default 8 s)" if kind == "traverse" else
                    "simulated time per point [s] (default: the paper's 13 s manoeuvre)")),
                option("--jobs", kind="positive_int", api=False,
                       help="local worker processes (default: all cores); with --scheduler, the workers the points "
                            "are cut into batches for (default: the cluster's threads)"),
                option("--scheduler", metavar="ADDRESS", api=False,
                       help="run the points on a Dask scheduler (dask.distributed), e.g. tcp://10.0.0.5:8786; each "
                            "Dask task is a batch of points"),
                option("--cache", metavar="DIR", file=True, help="cache of finished points (default OUT/cache)")]
    return out + [option("--out", metavar="DIR", default=f"study-{kind}", file=True, help="output folder"),
                  flag("--json", "print the study's JSON contract instead of a table", api=False)]


def _study(kind: str) -> Command:
    summary, description, example = STUDIES[kind]
    return Command(f"study {kind}", summary, description, tuple(study_options(kind)), epilog=f"example: {example}",
                   formatter="manual")


REPORT = Command(
    "report", "run the paper's studies and write one self-contained HTML report",
    "Runs the alpha, radius, COM, soil and Juno studies on the shipped models and writes OUT/report.html with "
    "figures, tables, trend agreement (rank correlation), the Juno comparison, the errata and the assumptions.",
    (option("--out", required=True, metavar="DIR", file=True, help="output folder"),
     option("--jobs", kind="int", api=False, help="local worker processes (default: all cores)"),
     option("--scheduler", metavar="ADDRESS", api=False, help="run the points on a Dask scheduler"),
     option("--duration", kind="positive_float", metavar="S",
            help="simulated time per point [s] (default: the paper's 13 s manoeuvre)"),
     option("--validate", metavar="DATA.csv", file=True,
            help="add a section comparing --validate-soil with single-wheel testbed data (the CSV of 'rover-pin "
                 "fit')"),
     option("--validate-soil", default="paper-table1", metavar="SOIL", file=True,
            help="the soil of the validation section (a name or TOML, e.g. from 'rover-pin fit'; default "
                 "paper-table1)")))

VIEW = Command(
    "view", "show a rover, its terrain and its observative reactions in Meshcat",
    "Serves a Meshcat scene on 127.0.0.1 (the next free port if the default is taken) and prints its URL; runs "
    "until Ctrl-C. With --html, writes a self-contained HTML file instead and exits.",
    (*model_options(),
     option("--accel", kind="float", metavar="M_S2", group="mode", help="forward acceleration [m/s^2]"),
     option("--torque", kind="float", metavar="N_M", group="mode", help="total drive torque [N·m]"),
     ALPHA, SPLIT, IGNORE_MIMIC,
     option("--com-shift", kind="float", metavar="M",
            help="move the chassis COM along the chassis (URDF) x axis first [m] (> 0 forward), as analyze does"),
     SLOPE, terrain_profile("terrain height profile CSV x_m,z_m (--profile: deprecated alias)"),
     option("--x", kind="float", default=0.0, metavar="M", help="abscissa of the chassis [m] (default 0)"),
     option("--html", metavar="FILE", file=True, help="write a self-contained HTML file and exit"),
     option("--commands", metavar="FILE", file=True,
            help="write the scene as Meshcat commands in JSON (no server; for a page that shows the scene already: "
                 "its viewer.handle_command applies them) and exit"),
     *options_3d()))

PLAYBACK = Command(
    "playback", "play a simulate run file as a Meshcat animation",
    "Animates a run file (time slider): the rover moving and sinking, its wheels turning, per-wheel force arrows, "
    "and slip by colour. Serves on 127.0.0.1 until Ctrl-C, or writes a self-contained HTML file with --html.",
    (positional("run", "run file from 'rover-pin simulate'", file=True),
     option("--urdf", file=True, help="check the run against this URDF (its SHA-256 must match the run's)"),
     option("--time-scale", "--speed", dest="speed", kind="positive_float", default=1.0, metavar="FACTOR",
            deprecated=True,
            help="playback speed against real time [-] (2: twice as fast; --speed: deprecated alias)"),
     option("--html", metavar="FILE", file=True, help="write a self-contained HTML file and exit"),
     option("--package-dir", kind="package_dir", repeat=True, metavar="NAME=DIR", file=True,
            help="folder of package NAME for package:// mesh names (ROS_PACKAGE_PATH and this environment's share "
                 "folders, e.g. example-robot-data's, are searched too)")))

SERVE = Command(
    "serve", "serve the HTTP API (the CLI's JSON contracts, a job store) and the design page",
    "Serves rover-pin over HTTP: GET/POST /rovers and /soils, POST /analyze, /wheel and /stability (the CLI's JSON "
    "contracts, synchronously), POST /jobs for simulate, study, report and fit (worker processes, a SQLite store "
    "that survives restarts), the design page at / and the OpenAPI docs at /docs. Binds 127.0.0.1 unless told "
    "otherwise; any other address needs --token. Binds the port it is given (SO_REUSEADDR, so a restart after a "
    "crash gets the same port) and exits with status 2 when another process holds it; --port 0 takes a free port, "
    "and the first line printed gives the address bound. Ctrl-C or SIGTERM stop it (running jobs go back to the "
    "queue); after a crash, jobs that were running are marked failed (interrupted) and their processes are gone.",
    (option("--host", default="127.0.0.1", api=False, help="address to bind"),
     option("--port", kind="port", default=8800, api=False, help="TCP port to bind (0: a free one, printed)"),
     option("--data", default="rover-pin-data", metavar="DIR", file=True,
            help="folder of the store (created if missing)"),
     option("--token", api=False, help="require 'Authorization: Bearer TOKEN' on every request"),
     option("--workers", kind="positive_int", api=False, help="job worker processes (default: all cores)")),
    epilog="example: rover-pin serve --data ./rover-pin-data   (then open http://127.0.0.1:8800/)",
    formatter="manual")

MAP = Command(
    "map", "traversability map: the observative indicators at every cell of an elevation model and every heading",
    "At each cell centre of the DEM (or of --region, every --step) and each heading, the rover rests with its chassis "
    "origin there, as 'analyze --3d --heightmap DEM --x X --y Y --heading H' rests it, and the reactions the ground "
    "must supply give: whether it stands, the wheels in contact, the smallest wheel load, the largest drive torque, "
    "the required friction ratio, the stability margin and the tip-over margin. No soil parameters. A pose is "
    "traversable where the rover stands with both margins > 0 and, with --mu, the friction it needs under the best "
    "wheel torques within MU (--traction split: under its own torque split). Rigid "
    "rovers are solved in batches (thousands of poses per second); articulated ones pose by pose.",
    (*model_options(),
     option("--heightmap", required=True, metavar="DEM", file=True,
            help="elevation model: .npz with x_m (nx), y_m (ny), z_m (ny x nx), a CSV x_m,y_m,z_m on a regular grid, "
                 "or a GeoTIFF/PDS DTM in a projected CRS (needs the 'dem' extra: pip install 'rover-pin[dem]'); "
                 "NaN and no-data cells are holes"),
     option("--region", kind="region", metavar="X0:X1,Y0:Y1", help="the part of the DEM to map [m] (default all)"),
     option("--step", kind="positive_float", metavar="M", help="cell spacing of the map [m] (default the DEM's)"),
     option("--headings", kind="positive_int", default=8, group="headings", metavar="N",
            help="N headings evenly over 360 deg, from 0 (default 8)"),
     option("--heading-list", kind="float_list", group="headings", metavar="A,B,...",
            help="these headings [deg] instead (yaw of the chassis x axis from world +x about +z)"),
     option("--accel", kind="float", default=0.0, metavar="M_S2",
            help="forward acceleration of the COM along the terrain [m/s^2] (default 0: at rest)"),
     option("--mu", kind="positive_float", metavar="MU",
            help="friction coefficient of the soil [-]: traversable only where the required friction ratio <= MU"),
     option("--traction", choices=("best", "split"), default="best",
            help="the friction --mu judges: best, the minimum friction requirement under the best wheel torques "
                 "(min_required_friction, default; about 0.2 ms more a pose); split, the rover's own torque split's "
                 "largest ratio (max_friction_ratio), the rule before"),
     option("--stiffness", kind="float_list", metavar="k1,k2,...",
            help="relative contact stiffness per wheel, front to rear (default equal)"),
     option("--out", metavar="MAP.npz", file=True, help="write the fields, aggregates and provenance (.npz)"),
     option("--geotiff", metavar="MAP.tif", file=True,
            help="write a Cloud-Optimized GeoTIFF (tiled, DEFLATE, overviews), one band per field and aggregate, "
                 "georeferenced as the input GeoTIFF (needs rasterio)"),
     option("--plot", metavar="FILE", file=True,
            help="hillshade of the DEM with the best heading's required friction ratio (.png, .svg or .pdf)"),
     flag("--per-heading", "with --plot: one panel per heading instead of the best heading"),
     option("--costmap", metavar="MAP.yaml", file=True,
            help="write a ROS map_server occupancy map (MAP.yaml and MAP.pgm beside it) on the map's grid: occupied "
                 "where the rover cannot go, unknown where the DEM has no data; ROS 1 and Nav2 load it"),
     option("--costmap-heading", choices=("best", "all"), default="best",
            help="with --costmap: a cell is free where the rover can go at some heading (best, default) or at every "
                 "heading (all)"),
     option("--jobs", kind="positive_int", api=False, metavar="N",
            help="worker processes sharing the tiles (default: all cores for maps of over 20 000 poses, 2 000 for an "
                 "articulated rover, else 1)"),
     option("--tile", kind="int", metavar="CELLS",
            help="a tile's side [cells]: the map is solved and cached tile by tile, CELLS x CELLS cells at every "
                 "heading (default: about 16 tiles, at most 64 cells a side for a rigid rover, 32 for an "
                 "articulated one)"),
     option("--cache", metavar="DIR", file=True, api=False,
            help="folder of finished tiles, reused by a rerun of the same map (default: beside --out, MAP.tiles; "
                 "none without --out)"),
     flag("--fresh", "solve every tile again, ignoring the cache (and writing it anew)", api=False),
     flag("--no-cache", "keep no tiles on disk", api=False),
     option("--scheduler", metavar="ADDRESS", api=False,
            help="solve the tiles on a Dask scheduler (dask.distributed, pip install 'rover-pin[dask]'), e.g. "
                 "tcp://10.0.0.5:8786; its workers must read the same URDF and DEM files"),
     option("--view", kind="float_list", metavar="X,Y", api=False,
            help="then show the map's cell nearest (X, Y) [m] in Meshcat at its best heading (the lowest required "
                 "friction ratio), as 'view --3d' shows it, until Ctrl-C"),
     option("--view-html", metavar="FILE", file=True, api=False,
            help="with --view: write that scene to a self-contained HTML file instead, and exit"),
     flag("--quiet", "no progress on stderr (by default a bar on a terminal, else a line about every 10 s with the "
          "rate and the time left)", api=False),
     JSON),
    epilog="example: rover-pin map juno --heightmap site.npz --headings 8 --mu 0.6 --plot map.png --out map.npz\n"
           "         rover-pin map juno --heightmap site.npz --view 40,25   (then the cell nearest x = 40, y = 25 m)",
    formatter="manual")

GLOSSARY = Command(
    "glossary", "each quantity's canonical name, symbol, unit, sign and frame",
    "One name per quantity: the canonical name of each quantity the contracts report, with its symbol, unit, sign "
    "and frame, and the older names that contracts still carry (deprecated, never dropped).",
    (flag("--json", "print the glossary as JSON instead of a table", api=False),))

COMMANDS: dict[str, Command] = {c.name: c for c in (
    ANALYZE, STABILITY, ROVERS, WHEEL, SOILS, FIT, VALIDATE, SIMULATE, SUMMARY, PLOT,
    *(_study(kind) for kind in STUDIES), REPORT, VIEW, PLAYBACK, MAP, SERVE, GLOSSARY)}
"""Every command by name ("analyze", "study alpha"), in the order of ``rover-pin --help``."""


def command(name: str) -> Command:
    """The command called ``name``.

    Raises:
        KeyError: There is no such command.
    """
    return COMMANDS[name]
