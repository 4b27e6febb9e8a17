/* A world for robots that run only the exported policy (adrs_policy.c); not part of the export.
 *
 * adrs_swarm_run steps N independent robots: each draws from its own counter-based stream, asks
 * its policy for the motion command, moves (the harness integrates x + v dt + sigma N(0, 1) and
 * applies the walls), senses the objects within r_e by plain distance checks over a uniform grid,
 * lets adrs_step decide and acts on the object at once. Robots act one after the other in index
 * order, so a robot senses what the robots before it left and never needs adrs_retarget.
 *
 * adrs_batch_step and adrs_batch_move run many recorded decisions and twin moves in one call
 * (the equality tests). Uses only <stdint.h> and <math.h>, like the export. */
#include <math.h>
#include <stdint.h>

#include "adrs_policy.h"

#define ADRS_OPEN 0
#define ADRS_REFLECTING 1
#define ADRS_PERIODIC 2

void adrs_batch_step(int64_t n, const int32_t *task, const double *x_start, const double *x, const int64_t *step,
                     const int64_t *sensed_start, const int32_t *sensed, const double *u, int32_t *out) {
    int64_t i;
    adrs_decision d;
    for (i = 0; i < n; i++) {
        int status = adrs_step(task[i], x_start + 3 * i, x + 3 * i, step[i], sensed + sensed_start[i],
                               (int32_t)(sensed_start[i + 1] - sensed_start[i]), u[i], &d);
        out[5 * i] = d.task;
        out[5 * i + 1] = d.reaction;
        out[5 * i + 2] = d.object;
        out[5 * i + 3] = d.object_kind;
        out[5 * i + 4] = status;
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

/* Step robots [n, 3 positions] for n_steps from step `first`. status: 0 flying, 1 left through an
 * open wall, 2 stopped (consumed). Objects: positions [n_obj, 3], kinds (-1 removed), listed by a
 * grid of cell edge >= r_e (cell c's objects: grid_list[grid_start[c] .. grid_start[c + 1])).
 * events [n, n_reactions] counts each robot's reactions; created [n_kinds] the products left,
 * from the reaction table created_start [n_reactions + 1] / created_kind. sensed: scratch of
 * `room` entries (ids and kinds); returns 0, or ADRS_OVERFULL / -1 (scratch too small) at the
 * first problem (robot and step in problem[0..1]). */
int adrs_swarm_run(int dim, int64_t n, uint64_t seed, int64_t first, int64_t n_steps, double *pos, int32_t *task,
                   uint8_t *status, const double *obj_pos, int32_t *obj_kind, const double *grid_lower,
                   double grid_cell, const int64_t *grid_shape, const int64_t *grid_start, const int64_t *grid_list,
                   const double *lower, const double *upper, const int32_t *kind_lo, const int32_t *kind_hi,
                   int64_t *events, int64_t n_reactions, const int64_t *created_start, const int32_t *created_kind,
                   int64_t *created, int64_t *sensed_id, int32_t *sensed_kind, int64_t room, int64_t *problem) {
    int64_t s, i, p;
    int a;
    for (s = first; s < first + n_steps; s++) {
        for (i = 0; i < n; i++) {
            adrs_command cmd;
            adrs_decision d;
            uint64_t state;
            double x[3], u;
            int32_t n_sensed = 0;
            int inside = 1, result, m;
            int64_t cell[3] = {0, 0, 0};
            if (status[i] != 0) continue;
            state = adrs_stream(seed, s, i);
            adrs_command_of(task[i], pos + 3 * i, s, &cmd);
            u = adrs_twin_move(&cmd, pos + 3 * i, dim, &state, x);
            for (a = 0; a < dim && inside; a++) inside = adrs_wall(&x[a], lower[a], upper[a], kind_lo[a], kind_hi[a]);
            if (!inside) {
                status[i] = 1;
                continue;
            }
            if (cmd.r_e > 0.0) {
                for (a = 0; a < dim; a++) {
                    int64_t c = (int64_t)floor((x[a] - grid_lower[a]) / grid_cell);
                    cell[a] = c < 0 ? 0 : (c >= grid_shape[a] ? grid_shape[a] - 1 : c);
                }
                for (m = 0; m < (dim == 1 ? 3 : (dim == 2 ? 9 : 27)); m++) {
                    int64_t flat = 0, stride = 1, code = m;
                    int ok = 1;
                    for (a = 0; a < dim; a++) {
                        int64_t c = cell[a] + code % 3 - 1;
                        code /= 3;
                        if (c < 0 || c >= grid_shape[a]) ok = 0;
                        flat += c * stride;
                        stride *= grid_shape[a];
                    }
                    if (!ok) continue;
                    for (p = grid_start[flat]; p < grid_start[flat + 1]; p++) {
                        int64_t j = grid_list[p];
                        double r2 = 0.0;
                        if (obj_kind[j] < 0) continue;
                        for (a = 0; a < dim; a++) r2 += (obj_pos[3 * j + a] - x[a]) * (obj_pos[3 * j + a] - x[a]);
                        if (r2 >= cmd.r_e * cmd.r_e) continue;
                        if (n_sensed >= room) {
                            problem[0] = i;
                            problem[1] = s;
                            return -1;
                        }
                        sensed_id[n_sensed] = j;
                        sensed_kind[n_sensed++] = obj_kind[j];
                    }
                }
            }
            result = adrs_step(task[i], pos + 3 * i, x, s, sensed_kind, n_sensed, u, &d);
            if (result != ADRS_OK) {
                problem[0] = i;
                problem[1] = s;
                return result;
            }
            for (a = 0; a < 3; a++) pos[3 * i + a] = x[a];
            if (d.reaction >= 0) {
                events[i * n_reactions + d.reaction] += 1;
                for (p = created_start[d.reaction]; p < created_start[d.reaction + 1]; p++) created[created_kind[p]] += 1;
                if (d.object >= 0) obj_kind[sensed_id[d.object]] = d.object_kind;
                task[i] = d.task;
                if (d.task < 0) status[i] = 2;
            }
        }
    }
    return 0;
}
