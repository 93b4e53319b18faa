/*
 * FumeTruck: FMI 2.0 co-simulation model of one truck, longitudinal only.
 *
 * Engine (full-load curve, linear friction, first-order torque response, idle and high-idle
 * governors, BSFC fuel map), automatic transmission (speed-based shifts with torque interruption,
 * a slipping converter in gear 1 at low speed), road load R = C1 + C2 v + C3 v^2 + m g sin a,
 * service brakes. Explicit Euler on fixed substeps of at most SUBSTEP_MAX inside fmi2DoStep.
 *
 * All variables live in one array indexed by value reference; the indices, start values and bounds
 * come from the generated variables.h (same table as modelDescription.xml).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "variables.h"

#define G_N 9.80665          /* standard gravity, m/s^2 */
#define SUBSTEP_MAX 0.002    /* s */
#define GOV_DROOP_RPM 150.0  /* high-idle governor: fuel falls to zero over this band */
#define KICKDOWN_PEDAL 0.95  /* "floored" */
#define N_WOT 6
#define MAX_GEARS 7
#define RPM_PER_RADPS (30.0 / 3.14159265358979323846) /* rpm per rad/s */

typedef struct {
    double v;           /* m/s, never negative */
    double x;           /* m */
    double t_ind;       /* indicated torque after the first-order lag, N.m */
    double fuel_l;
    double shift_left;  /* s of torque interruption still to go */
    double accel;       /* dv/dt of the last substep */
    int gear;           /* 1..n_gears */
} State;

/* Everything an FMU state snapshot has to restore. */
typedef struct {
    double var[N_VARS];
    State s;
} Data;

typedef struct {
    Data d;
    const fmi2CallbackFunctions *cb;
    char *name;
} Instance;

/* Algebraic quantities at one state; also written to the output variables. */
typedef struct {
    double t_ind_target;
    double f_wheel;     /* tractive force before brakes, N */
    double f_brake;     /* magnitude, N */
    double c1;          /* N */
    double f_dyn;       /* C2 v + C3 v^2 + m g sin a, N (signed) */
    double mass;
    double fuel_lph;
} Eval;

#define VAR(d, NAME) ((d)->var[VR_##NAME])

static void log_msg(const Instance *in, fmi2Status status, const char *msg) {
    if (in->cb && in->cb->logger)
        in->cb->logger(in->cb->componentEnvironment, in->name, status, "error", "%s", msg);
}

static double clamp(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

static int n_gears(const Data *d) { return (int)clamp(floor(VAR(d, N_GEARS) + 0.5), 1, MAX_GEARS); }

static double ratio(const Data *d, int gear) { return d->var[VR_GEAR_RATIO_1 + gear - 1]; }

/* Engine speed the wheels impose in `gear`. */
static double wheel_rpm(const Data *d, double v, int gear) {
    return v / VAR(d, WHEEL_RADIUS_M) * ratio(d, gear) * VAR(d, FINAL_DRIVE) * RPM_PER_RADPS;
}

/* Published (net brake) full-load torque, linear between the points, clamped at the ends. */
static double wot_net(const Data *d, double n) {
    const double *rpm = &d->var[VR_WOT_RPM_1], *nm = &d->var[VR_WOT_NM_1];
    if (n <= rpm[0]) return nm[0];
    for (int i = 1; i < N_WOT; i++)
        if (n < rpm[i]) return nm[i - 1] + (nm[i] - nm[i - 1]) * (n - rpm[i - 1]) / (rpm[i] - rpm[i - 1]);
    return nm[N_WOT - 1];
}

static double peak_torque_rpm(const Data *d) {
    int best = 0;
    for (int i = 1; i < N_WOT; i++)
        if (d->var[VR_WOT_NM_1 + i] > d->var[VR_WOT_NM_1 + best]) best = i;
    return d->var[VR_WOT_RPM_1 + best];
}

/* Friction of the healthy engine, linear in speed; the fault multiplier is applied by the caller. */
static double friction_nominal(const Data *d, double n) {
    double idle = VAR(d, IDLE_RPM), span = VAR(d, GOVERNED_RPM) - idle;
    double f0 = VAR(d, FRICTION_NM_AT_IDLE), f1 = VAR(d, FRICTION_NM_AT_GOVERNED);
    double f = span > 0 ? f0 + (f1 - f0) * (n - idle) / span : f0;
    return f > 0 ? f : 0;
}

/* BSFC shape: 1 at (bsfc_best_rpm, 75 % load), +~10 % toward rated speed, and a load term that
 * rises gently toward full load and steeply at light load (about 1.6x at 25 %, 2.9x at 10 %). */
static double bsfc(const Data *d, double n, double load) {
    double u = (n - VAR(d, BSFC_BEST_RPM)) / fmax(VAR(d, GOVERNED_RPM) - VAR(d, IDLE_RPM), 1.0);
    double l = clamp(load, 0.0, 1.2);
    double speed_term = 1.0 + 0.25 * u * u;
    double load_term = 1.0 + 0.8 * (l - 0.75) * (l - 0.75) / (l + 0.08);
    return VAR(d, BSFC_MIN_G_PER_KWH) * speed_term * load_term;
}

/* Indicated torque the driver and the high-idle governor ask for at speed n. */
static double indicated_demand(const Data *d, double n, double pedal) {
    double gov = clamp(1.0 - (n - VAR(d, GOVERNED_RPM)) / GOV_DROOP_RPM, 0, 1);
    return fmin(pedal, gov) * (wot_net(d, n) + friction_nominal(d, n));
}

/* Steady tractive force in `gear` at engine speed n and the current pedal. */
static double steady_pull(const Data *d, double n, int gear) {
    double t = indicated_demand(d, n, clamp(VAR(d, ACCEL_PEDAL), 0, 1))
               - friction_nominal(d, n) * VAR(d, FRICTION_MULTIPLIER);
    double k = ratio(d, gear) * VAR(d, FINAL_DRIVE) / VAR(d, WHEEL_RADIUS_M), eta = VAR(d, DRIVELINE_EFFICIENCY);
    return t >= 0 ? t * k * eta : t * k / eta;
}

static Eval evaluate(Data *d) {
    const State *s = &d->s;
    Eval e;
    double v = s->v;
    double pedal = clamp(VAR(d, ACCEL_PEDAL), 0, 1), brake = clamp(VAR(d, BRAKE_PEDAL), 0, 1);
    double alpha = atan(VAR(d, GRADE));
    int gear = s->gear;
    double ig = ratio(d, gear), ifd = VAR(d, FINAL_DRIVE), r = VAR(d, WHEEL_RADIUS_M);
    double eta = VAR(d, DRIVELINE_EFFICIENCY), idle = VAR(d, IDLE_RPM);
    int shifting = s->shift_left > 0;
    /* Gear 1 below lockup speed runs on the converter: the engine can't fall below idle, and the
     * converter is taken as torque ratio 1 (no multiplication). */
    int slipping = gear == 1 && v < VAR(d, LOCKUP_SPEED_MPS);
    double n_w = wheel_rpm(d, v, gear);
    double n = slipping && n_w < idle ? idle : n_w;

    /* wot_nm is net torque of the healthy engine; combustion can deliver that plus its friction. */
    double fric_nom = friction_nominal(d, n);
    double fric = fric_nom * VAR(d, FRICTION_MULTIPLIER);
    double wot_ind = wot_net(d, n) + fric_nom;
    double demand = pedal * wot_ind;
    double target = indicated_demand(d, n, pedal);
    if (slipping && n_w <= idle) target = fmax(target, fric); /* idle governor holds idle */
    if (shifting) target = fric;                              /* transmission asks for zero torque */
    e.t_ind_target = target;

    double t_net = s->t_ind - fric;
    double k = ig * ifd / r;
    /* Efficiency loses power in either direction: multiply when driving, divide when motoring. */
    double f_wheel = t_net >= 0 ? t_net * k * eta : t_net * k / eta;
    if (shifting || (slipping && t_net < 0)) f_wheel = 0; /* a slipping converter passes no overrun */

    double m = VAR(d, MASS_KG);
    e.mass = m;
    e.c1 = VAR(d, CRR) * VAR(d, ROLLING_MULTIPLIER) * m * G_N * cos(alpha);
    double c2 = VAR(d, C2_N_PER_MPS), c3 = 0.5 * VAR(d, AIR_DENSITY) * VAR(d, CDA_M2);
    e.f_dyn = c2 * v + c3 * v * v + m * G_N * sin(alpha);
    e.f_wheel = f_wheel;
    e.f_brake = brake * VAR(d, BRAKE_MAX_FORCE_N);

    /* Fuel: none on overrun (no indicated torque). Otherwise idle fuel while serving the friction,
     * plus the map on the work above the healthy engine's friction; that work includes any extra
     * (faulty) friction, so a friction fault shows in fuel at the same road load. */
    double fuel = 0;
    if (s->t_ind > 0) {
        fuel = VAR(d, IDLE_FUEL_LPH) * (fric_nom > 0 ? fmin(s->t_ind / fric_nom, 1.0) : 1.0);
        double t_work = s->t_ind - fric_nom, wot = wot_net(d, n);
        if (t_work > 0 && wot > 0) {
            double p_kw = t_work * n / RPM_PER_RADPS / 1000.0;
            fuel += bsfc(d, n, t_work / wot) * VAR(d, BSFC_MULTIPLIER) * p_kw / 1000.0
                    / VAR(d, FUEL_DENSITY_KG_PER_L);
        }
    }
    e.fuel_lph = fuel;

    double ref = VAR(d, REF_TORQUE_NM);
    VAR(d, SPEED_MPS) = v;
    VAR(d, ACCEL_MPS2) = s->accel;
    VAR(d, DISTANCE_M) = s->x;
    VAR(d, ENGINE_SPEED_RPM) = n;
    VAR(d, ENGINE_TORQUE_NM) = t_net;
    VAR(d, INDICATED_TORQUE_PCT) = 100.0 * s->t_ind / ref;
    VAR(d, FRICTION_TORQUE_PCT) = 100.0 * fric / ref;
    VAR(d, DRIVER_DEMAND_PCT) = 100.0 * demand / ref;
    VAR(d, MAX_AVAILABLE_PCT) = 100.0 * wot_ind / ref;
    VAR(d, GEAR) = gear;
    VAR(d, GEAR_RATIO) = ig;
    VAR(d, SHIFT_IN_PROGRESS) = shifting;
    VAR(d, LOCKUP_ENGAGED) = !slipping;
    VAR(d, WHEEL_FORCE_N) = f_wheel;
    VAR(d, BRAKE_FORCE_N) = e.f_brake;
    VAR(d, C1_N) = e.c1;
    VAR(d, C2_N_PER_MPS_OUT) = c2;
    VAR(d, C3_N_PER_MPS2) = c3;
    VAR(d, RESISTANCE_N) = e.c1 + e.f_dyn;
    VAR(d, FUEL_RATE_LPH) = fuel;
    VAR(d, FUEL_USED_L) = s->fuel_l;
    VAR(d, ACCEL_PEDAL_OUT) = pedal;
    return e;
}

static void start_shift(Data *d, int gear) {
    d->s.gear = gear;
    d->s.shift_left = VAR(d, SHIFT_TIME_S);
}

/* Shift by engine speed with hysteresis. Like a load-sensing shift schedule, an upshift waits until
 * the next gear can take it: the road load (grade, brakes) must not pull the speed below the next
 * gear's downshift point during the torque interruption and rebuild, and the next gear must still pull
 * the road load at the current pedal (downhill: engine braking in the next gear must not exceed the
 * pull of the slope); otherwise grades make the gears hunt. Kick down when floored and
 * lugging below peak torque, but only into a gear that leaves the engine at most midway between the
 * shift speeds, so that a kick-down right after an upshift (which lands low on wide steps) can't hunt. */
static void shift_logic(Data *d, const Eval *e) {
    int gear = d->s.gear;
    double v = d->s.v, n = wheel_rpm(d, v, gear);
    double up = VAR(d, UPSHIFT_RPM), down = VAR(d, DOWNSHIFT_RPM);
    if (gear > n_gears(d)) {
        start_shift(d, n_gears(d));
    } else if (gear < n_gears(d) && n > up) {
        double load = e->c1 + e->f_dyn + e->f_brake;
        double v_after = v - load / e->mass * (VAR(d, SHIFT_TIME_S) + VAR(d, TORQUE_TAU_S));
        double n_next = wheel_rpm(d, v_after, gear + 1);
        if (n_next > down && steady_pull(d, n_next, gear + 1) > load) start_shift(d, gear + 1);
    } else if (gear > 1) {
        double n_lower = wheel_rpm(d, v, gear - 1);
        int lugging = VAR(d, ACCEL_PEDAL) >= KICKDOWN_PEDAL && n < peak_torque_rpm(d)
                      && n_lower < 0.5 * (up + down);
        if ((n < down && n_lower < up) || lugging) start_shift(d, gear - 1);
    }
}

static void substep(Data *d, double h) {
    State *s = &d->s;
    Eval e = evaluate(d);
    /* No rotating-inertia equivalent mass yet: m_eq = m. */
    double a;
    if (s->v > 0) {
        a = (e.f_wheel - e.c1 - e.f_dyn - e.f_brake) / e.mass;
    } else {
        /* At standstill rolling resistance and brakes hold like static friction, up to their size;
         * the truck never rolls backwards. */
        double push = e.f_wheel - e.f_dyn, hold = e.c1 + e.f_brake;
        a = push > hold ? (push - hold) / e.mass : 0;
    }
    double v_new = s->v + a * h;
    if (v_new < 0) v_new = 0;
    s->accel = (v_new - s->v) / h;
    s->x += 0.5 * (s->v + v_new) * h;
    s->v = v_new;
    s->fuel_l += e.fuel_lph * h / 3600.0;
    double tau = VAR(d, TORQUE_TAU_S);
    s->t_ind += (e.t_ind_target - s->t_ind) * (tau > 0 ? -expm1(-h / tau) : 1.0);
    /* settle exactly: the exponential never reaches zero, and overrun must reach a true fuel cut */
    if (fabs(e.t_ind_target - s->t_ind) < 1e-3) s->t_ind = e.t_ind_target;
    if (s->shift_left > 0) s->shift_left -= h;
    else shift_logic(d, &e);
}

static void initialize_state(Data *d) {
    State *s = &d->s;
    memset(s, 0, sizeof *s);
    s->v = VAR(d, INITIAL_SPEED_MPS);
    s->gear = 1;
    while (s->gear < n_gears(d) && wheel_rpm(d, s->v, s->gear) > VAR(d, UPSHIFT_RPM)) s->gear++;
    s->t_ind = evaluate(d).t_ind_target; /* start in torque equilibrium with the inputs */
    evaluate(d);
}

/* ---------------------------------------------------------------- FMI 2.0 interface */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    /* the model logs only errors, and always: nothing to switch */
    (void)c;
    (void)loggingOn;
    (void)nCategories;
    (void)categories;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation;
    (void)visible;
    (void)loggingOn;
    if (fmuType != fmi2CoSimulation || !fmuGUID || strcmp(fmuGUID, FUME_GUID) != 0) return NULL;
    Instance *in = calloc(1, sizeof *in);
    if (!in) return NULL;
    const char *name = instanceName ? instanceName : "FumeTruck";
    in->name = malloc(strlen(name) + 1);
    if (!in->name) {
        free(in);
        return NULL;
    }
    strcpy(in->name, name);
    in->cb = functions;
    memcpy(in->d.var, VAR_START, sizeof VAR_START);
    initialize_state(&in->d);
    return in;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *in = c;
    if (!in) return;
    free(in->name);
    free(in);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)c;
    (void)toleranceDefined;
    (void)tolerance;
    (void)startTime;
    (void)stopTimeDefined;
    (void)stopTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    (void)c;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    initialize_state(&((Instance *)c)->d);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    (void)c;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *in = c;
    memcpy(in->d.var, VAR_START, sizeof VAR_START);
    initialize_state(&in->d);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Instance *in = c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_VARS) return fmi2Error;
        value[i] = in->d.var[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    Instance *in = c;
    char msg[160];
    for (size_t i = 0; i < nvr; i++) {
        fmi2ValueReference r = vr[i];
        if (r >= N_VARS || VAR_CAUSALITY[r] == CAUSALITY_OUTPUT) {
            snprintf(msg, sizeof msg, "value reference %u can't be set", (unsigned)r);
            log_msg(in, fmi2Error, msg);
            return fmi2Error;
        }
        /* Inputs are clamped where they are used; parameters must be in range. */
        if (isnan(value[i]) ||
            (VAR_CAUSALITY[r] == CAUSALITY_PARAMETER && (value[i] < VAR_MIN[r] || value[i] > VAR_MAX[r]))) {
            snprintf(msg, sizeof msg, "%s = %g is outside [%g, %g]", VAR_NAME[r], value[i], VAR_MIN[r],
                     VAR_MAX[r]);
            log_msg(in, fmi2Error, msg);
            return fmi2Error;
        }
        in->d.var[r] = value[i];
    }
    /* Keep outputs consistent with what was just set, e.g. resistance after a mass change. */
    evaluate(&in->d);
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    (void)c;
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    (void)c;
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)c;
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    (void)c;
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    (void)c;
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    (void)c;
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Instance *in = c;
    if (!*FMUstate) *FMUstate = malloc(sizeof(Data));
    if (!*FMUstate) return fmi2Error;
    memcpy(*FMUstate, &in->d, sizeof(Data));
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    memcpy(&((Instance *)c)->d, FMUstate, sizeof(Data));
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)c;
    free(*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

/* Serialized form: the raw Data struct (same binary, same platform). */
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)c;
    (void)FMUstate;
    *size = sizeof(Data);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    (void)c;
    if (size < sizeof(Data)) return fmi2Error;
    memcpy(serializedState, FMUstate, sizeof(Data));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    (void)c;
    if (size != sizeof(Data)) return fmi2Error;
    if (!*FMUstate) *FMUstate = malloc(sizeof(Data));
    if (!*FMUstate) return fmi2Error;
    memcpy(*FMUstate, serializedState, sizeof(Data));
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)c;
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return fmi2Error; /* providesDirectionalDerivative is not declared */
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)c;
    (void)vr;
    (void)order;
    (void)value;
    return nvr == 0 ? fmi2OK : fmi2Error; /* inputs are held constant over a step */
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)c;
    (void)vr;
    (void)order;
    (void)value;
    return nvr == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)currentCommunicationPoint;
    (void)noSetFMUStatePriorToCurrentPoint;
    Instance *in = c;
    if (!(communicationStepSize > 0)) return communicationStepSize == 0 ? fmi2OK : fmi2Error;
    int n = (int)ceil(communicationStepSize / SUBSTEP_MAX - 1e-9);
    double h = communicationStepSize / n;
    for (int i = 0; i < n; i++) substep(&in->d, h);
    evaluate(&in->d);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    (void)c;
    return fmi2Error; /* doStep never returns fmi2Pending */
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}
