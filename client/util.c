#include "cli.h"

#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

static int progress_shown;
static volatile sig_atomic_t interrupted;

static void on_signal(int sig)
{
    interrupted = sig;
}

void cli_cancel_on_signals(void)
{
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sa.sa_flags = SA_RESETHAND; /* a second signal stops the process at once */
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
}

int cli_interrupted(void)
{
    return (int)interrupted;
}

int cli_progress(void *user, const char *stage, size_t done, size_t total)
{
    (void)user;
    if (interrupted) return 1;
    if (!isatty(STDERR_FILENO) || total == 0) return 0;
    static struct timespec last;
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    double dt = (double)(now.tv_sec - last.tv_sec) +
                1e-9 * (double)(now.tv_nsec - last.tv_nsec);
    if (done < total && dt < 0.1) return 0;
    last = now;
    int width = 30, fill = (int)((double)width * (double)done / (double)total);
    char bar[32];
    for (int i = 0; i < width; i++) bar[i] = i < fill ? '#' : '.';
    bar[width] = '\0';
    fprintf(stderr, "\r%-8s [%s] %5.1f%% (%zu/%zu)", stage ? stage : "", bar,
            100.0 * (double)done / (double)total, done, total);
    progress_shown = 1;
    return 0;
}

void cli_progress_end(void)
{
    if (progress_shown) fputc('\n', stderr);
    progress_shown = 0;
}

const cb_read_options *cli_read_model(void)
{
    /* Fanned quads: a model and its deformed copy get the same triangles
     * (what measure and report compare). */
    static const cb_read_options o = {.skip = CB_READ_SKIP_FACES | CB_READ_SKIP_ATTRIBUTES |
                                              CB_READ_FAN_QUADS};
    return &o;
}

const cb_read_options *cli_read_cage(void)
{
    static const cb_read_options o = {.skip = CB_READ_SKIP_ATTRIBUTES};
    return &o;
}

int cli_print_json(char *text)
{
    if (!text) {
        fprintf(stderr, "cagebind: out of memory\n");
        return 1;
    }
    puts(text);
    free(text);
    return 0;
}
