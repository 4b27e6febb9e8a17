/* A world for robots that run only the exported policy (adrs_policy.c); not part of the export.
 *
 * adrs_swarm_run steps N independent robots through the step contract of docs/robots.md: each
 * draws from its own counter-based stream and moves by its command (the harness integrates
 * x + v dt + sigma N(0, 1) and applies the walls); then each senses the objects within r_e by
 * plain distance checks over a uniform grid, hears the tasks of the robots within r_e (the
 * message round's broadcast) and lets adrs_step decide; the step's claims are settled by every
 * robot they name with adrs_resolve; last the robots act in index order, each calling
 * adrs_retarget when a robot before it changed its object first.
 *
 * adrs_batch_step and adrs_batch_move run many recorded decisions and twin moves in one call
 * (the equality tests). Uses only <stdint.h> and <math.h>, like the export. */
#include <math.h>
#include <stdint.h>

#include "adrs_policy.h"

#define ADRS_OPEN 0
#define ADRS_REFLECTING 1
#define ADRS_PERIODIC 2

/* out [n, 7]: task, reaction, object, object_kind, status, partner, partner_task */
void adrs_batch_step(int64_t n, const int32_t *task, const double *x_start, const double *x, const int64_t *step,
                     const int64_t *sensed_start, const int32_t *sensed, const int64_t *heard_start,
                     const int32_t *heard, const double *u, int32_t *out) {
    int64_t i;
    adrs_decision d;
    for (i = 0; i < n; i++) {
        int status = adrs_step(task[i], x_start + 3 * i, x + 3 * i, step[i], sensed + sensed_start[i],
                               (int32_t)(sensed_start[i + 1] - sensed_start[i]), heard + heard_start[i],
                               (int32_t)(heard_start[i + 1] - heard_start[i]), u[i], &d);
        out[7 * i] = d.task;
        out[7 * i + 1] = d.reaction;
        out[7 * i + 2] = d.object;
        out[7 * i + 3] = d.object_kind;
        out[7 * i + 4] = status;
        out[7 * i + 5] = d.partner;
        out[7 * i + 6] = d.partner_task;
    }
}

/* The twin's draws and move before the walls: u, then x_start + v dt + sigma Z per axis. */
static double adrs_twin_move(const adrs_command *cmd, const double *x_start, int dim, uint64_t *state, double *x) {
    double u = adrs_uniform(state);
    int a;
    for (a = 0; a < 3; a++) x[a] = a < dim ? x_start[a] + cmd->velocity[a] * ADRS_DT : 0.0;
    for (a = 0; a < dim; a++) x[a] = x[a] + cmd->sigma * adrs_normal(state);
    return u;
}

void adrs_batch_move(int64_t n, uint64_t seed, int dim, const int32_t *task, const int64_t *robot,
                     const int64_t *step, const double *x_start, double *x, double *u, double *velocity) {
    int64_t i;
    adrs_command cmd;
    for (i = 0; i < n; i++) {
        uint64_t state = adrs_stream(seed, step[i], robot[i]);
        adrs_command_of(task[i], x_start + 3 * i, step[i], &cmd);
        u[i] = adrs_twin_move(&cmd, x_start + 3 * i, dim, &state, x + 3 * i);
        velocity[3 * i] = cmd.velocity[0];
        velocity[3 * i + 1] = cmd.velocity[1];
        velocity[3 * i + 2] = cmd.velocity[2];
    }
}

/* One coordinate back into [lo, hi) through reflecting or periodic walls; 0 if it crossed an open one. */
static int adrs_wall(double *x, double lo, double hi, int32_t kind_lo, int32_t kind_hi) {
    int k;
    for (k = 0; k < 64 && !(lo <= *x && *x < hi); k++) {
        int32_t kind = *x < lo ? kind_lo : kind_hi;
        double wall = *x < lo ? lo : hi;
        if (kind == ADRS_OPEN) return 0;
        *x = kind == ADRS_REFLECTING ? 2.0 * wall - *x : lo + fmod(fmod(*x - lo, hi - lo) + (hi - lo), hi - lo);
    }
    if (*x >= hi) *x = nextafter(hi, lo);
    if (*x < lo) *x = lo;
    return 1;
}

/* The grid cell of x and the 3^dim cells around it: flat indices into cells[], -1 outside. */
static int adrs_around(int dim, const double *x, const double *grid_lower, double grid_cell, const int64_t *grid_shape,
                       int64_t *cells) {
    int64_t cell[3] = {0, 0, 0};
    int a, m, n_m = dim == 1 ? 3 : (dim == 2 ? 9 : 27);
    for (a = 0; a < dim; a++) {
        int64_t c = (int64_t)floor((x[a] - grid_lower[a]) / grid_cell);
        cell[a] = c < 0 ? 0 : (c >= grid_shape[a] ? grid_shape[a] - 1 : c);
    }
    for (m = 0; m < n_m; m++) {
        int64_t flat = 0, stride = 1, code = m;
        for (a = 0; a < dim; a++) {
            int64_t c = cell[a] + code % 3 - 1;
            code /= 3;
            if (c < 0 || c >= grid_shape[a]) flat = -1;
            if (flat >= 0) flat += c * stride;
            stride *= grid_shape[a];
        }
        cells[m] = flat;
    }
    return n_m;
}

static int64_t adrs_cell_of(int dim, const double *x, const double *grid_lower, double grid_cell,
                            const int64_t *grid_shape) {
    int64_t flat = 0, stride = 1;
    int a;
    for (a = 0; a < dim; a++) {
        int64_t c = (int64_t)floor((x[a] - grid_lower[a]) / grid_cell);
        c = c < 0 ? 0 : (c >= grid_shape[a] ? grid_shape[a] - 1 : c);
        flat += c * stride;
        stride *= grid_shape[a];
    }
    return flat;
}

static double adrs_dist2(int dim, const double *a, const double *b) {
    double r2 = 0.0;
    int k;
    for (k = 0; k < dim; k++) r2 += (a[k] - b[k]) * (a[k] - b[k]);
    return r2;
}

/* Step robots [n, 3 positions] for n_steps from step `first`. status: 0 flying, 1 left through an
 * open wall, 2 stopped (consumed). Objects: positions [n_obj, 3], kinds (-1 removed), listed by a
 * grid of cell edge >= r_e (cell c's objects: grid_list[grid_start[c] .. grid_start[c + 1])).
 * events [n, n_reactions] counts each robot's reactions (a pair: its actor's); created [n_kinds]
 * the products left, from the reaction table created_start [n_reactions + 1] / created_kind;
 * is_pair [n_reactions]: 1 for a reaction between two robots. Scratch: sensed ids and kinds of
 * `room` entries; per robot x_new [n, 3], u_of [n] (its u), stream [n] (after its normals), decision [n], object [n] (its object's id),
 * seen [n] (that object's kind when sensed), claims [n] and claim_state [n], robot_start
 * [n_cells + 1] and robot_list [n] (the robots' grid). Returns 0, or ADRS_OVERFULL / -1
 * (scratch too small) / ADRS_BAD_CLAIMS at the first problem (robot and step in problem[0..1]). */
int adrs_swarm_run(int dim, int64_t n, uint64_t seed, int64_t first, int64_t n_steps, double *pos, int32_t *task,
                   uint8_t *status, const double *obj_pos, int32_t *obj_kind, const double *grid_lower,
                   double grid_cell, const int64_t *grid_shape, const int64_t *grid_start, const int64_t *grid_list,
                   const double *lower, const double *upper, const int32_t *kind_lo, const int32_t *kind_hi,
                   int64_t *events, int64_t n_reactions, const int64_t *created_start, const int32_t *created_kind,
                   int64_t *created, const uint8_t *is_pair, int64_t *sensed_id, int32_t *sensed_kind,
                   int64_t room, double *x_new, double *u_of, uint64_t *stream, adrs_decision *decision, int64_t *object,
                   int32_t *seen, adrs_claim *claims, uint8_t *claim_state, int64_t *robot_start,
                   int64_t *robot_list, int64_t *problem) {
    int64_t s, i, p, c, n_cells = 1, around[27];
    int a, m, n_m;
    for (a = 0; a < dim; a++) n_cells *= grid_shape[a];
    for (s = first; s < first + n_steps; s++) {
        int32_t n_claims = 0;
        /* 1. every robot draws u and moves (the message round needs everyone's new position) */
        for (i = 0; i < n; i++) {
            adrs_command cmd;
            int inside = 1;
            double *x = x_new + 3 * i;
            if (status[i] != 0) continue;
            stream[i] = adrs_stream(seed, s, i);
            adrs_command_of(task[i], pos + 3 * i, s, &cmd);
            u_of[i] = adrs_twin_move(&cmd, pos + 3 * i, dim, &stream[i], x);
            for (a = 0; a < dim && inside; a++) inside = adrs_wall(&x[a], lower[a], upper[a], kind_lo[a], kind_hi[a]);
            if (!inside) status[i] = 1;
        }
        /* 2. the broadcast: the flying robots listed by the cell they are in now */
        if (ADRS_PAIRS) {
            for (c = 0; c <= n_cells; c++) robot_start[c] = 0;
            for (i = 0; i < n; i++)
                if (status[i] == 0) robot_start[adrs_cell_of(dim, x_new + 3 * i, grid_lower, grid_cell, grid_shape) + 1]++;
            for (c = 0; c < n_cells; c++) robot_start[c + 1] += robot_start[c];
            for (i = 0; i < n; i++)
                if (status[i] == 0) {
                    c = adrs_cell_of(dim, x_new + 3 * i, grid_lower, grid_cell, grid_shape);
                    robot_list[robot_start[c]++] = i;
                }
            for (c = n_cells; c > 0; c--) robot_start[c] = robot_start[c - 1];
            robot_start[0] = 0;
        }
        /* 3. every robot senses, hears and decides (objects and tasks as at the start of the step) */
        for (i = 0; i < n; i++) {
            adrs_command cmd;
            const double *x = x_new + 3 * i;
            int32_t n_sensed = 0, n_heard = 0;
            int result;
            if (status[i] != 0) continue;
            adrs_command_of(task[i], pos + 3 * i, s, &cmd);
            if (cmd.r_e > 0.0) {
                n_m = adrs_around(dim, x, grid_lower, grid_cell, grid_shape, around);
                for (m = 0; m < n_m; m++) {
                    if (around[m] < 0) continue;
                    for (p = grid_start[around[m]]; p < grid_start[around[m] + 1]; p++) {
                        int64_t j = grid_list[p];
                        if (obj_kind[j] < 0 || adrs_dist2(dim, obj_pos + 3 * j, x) >= cmd.r_e * cmd.r_e) continue;
                        if (n_sensed >= room) goto full;
                        sensed_id[n_sensed] = j;
                        sensed_kind[n_sensed++] = obj_kind[j];
                    }
                }
                for (m = 0; ADRS_PAIRS && m < n_m; m++) {
                    if (around[m] < 0) continue;
                    for (p = robot_start[around[m]]; p < robot_start[around[m] + 1]; p++) {
                        int64_t j = robot_list[p];
                        if (j == i || adrs_dist2(dim, x_new + 3 * j, x) >= cmd.r_e * cmd.r_e) continue;
                        if (n_sensed + n_heard >= room) goto full;
                        sensed_id[room - 1 - n_heard] = j; /* heard robots fill the scratch from its end */
                        sensed_kind[room - 1 - n_heard++] = task[j];
                    }
                }
            }
            result = adrs_step(task[i], pos + 3 * i, x, s, sensed_kind, n_sensed, sensed_kind + room - n_heard,
                               n_heard, u_of[i], &decision[i]);
            if (result != ADRS_OK) {
                problem[0] = i;
                problem[1] = s;
                return result;
            }
            object[i] = decision[i].object >= 0 ? sensed_id[decision[i].object] : -1;
            seen[i] = decision[i].object >= 0 ? sensed_kind[decision[i].object] : -1;
            if (decision[i].partner >= 0) { /* the heard list was filled backwards */
                claims[n_claims].actor = i;
                claims[n_claims].partner = sensed_id[room - n_heard + decision[i].partner];
                claims[n_claims++].reaction = decision[i].reaction;
            }
        }
        /* 4. the claims' second phase: every robot a claim names settles it */
        for (p = 0; p < 2 * (int64_t)n_claims; p++) {
            int64_t j = p % 2 ? claims[p / 2].partner : claims[p / 2].actor;
            if (adrs_resolve(j, task[j], x_new + 3 * j, s, claims, n_claims, claim_state, &decision[j]) != ADRS_OK) {
                problem[0] = j;
                problem[1] = s;
                return ADRS_BAD_CLAIMS;
            }
            if (decision[j].reaction >= 0 && is_pair[decision[j].reaction] && decision[j].partner < 0)
                object[j] = -1; /* taken as a partner: its own choice dropped */
        }
        /* 5. the robots act in index order; an object changed by a robot before: adrs_retarget */
        for (i = 0; i < n; i++) {
            adrs_decision *d = &decision[i];
            if (status[i] != 0) continue;
            for (a = 0; a < 3; a++) pos[3 * i + a] = x_new[3 * i + a];
            if (object[i] >= 0 && obj_kind[object[i]] != seen[i]) {
                adrs_retarget(task[i], d->reaction, obj_kind[object[i]], obj_pos + 3 * object[i], s,
                              adrs_uniform(&stream[i]), d);
            }
            if (d->reaction < 0) continue;
            if (!is_pair[d->reaction] || d->partner >= 0) { /* the actor counts a pair, not its partner */
                events[i * n_reactions + d->reaction] += 1;
                for (p = created_start[d->reaction]; p < created_start[d->reaction + 1]; p++)
                    created[created_kind[p]] += 1;
            }
            if (object[i] >= 0) obj_kind[object[i]] = d->object_kind;
            task[i] = d->task;
            if (d->task < 0) status[i] = 2;
        }
    }
    return 0;
full:
    problem[0] = i;
    problem[1] = s;
    return -1;
}
