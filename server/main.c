/* cagebindd: parse the configuration, start the server, wait for SIGINT or
 * SIGTERM, stop gracefully; SIGHUP reads the token file again.
 * `cagebindd token ...` manages the token file instead. */
#include "cbd.h"

#include <signal.h>
#include <string.h>

#if defined(__SANITIZE_ADDRESS__)
/* LLVM inside the OpenCL stack (PoCL) replaces a worker thread's alternate
 * signal stack; ASan then fails to unmap its own when the thread exits. */
const char *__asan_default_options(void);
const char *__asan_default_options(void)
{
    return "use_sigaltstack=0";
}
#endif

int main(int argc, char **argv)
{
    cbd_config cfg;
    char msg[1024];
    if (argc > 1 && strcmp(argv[1], "token") == 0) return cbd_token_main(argc - 1, argv + 1);
    cbd_config_defaults(&cfg);
    int rc = cbd_config_parse_args(&cfg, argc, argv, msg, sizeof msg);
    if (rc == 1) return 0;
    if (rc < 0) {
        fprintf(stderr, "cagebindd: %s\n", msg);
        return 2;
    }
    /* Block the stop signals in every thread; main waits for them. */
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGINT);
    sigaddset(&set, SIGTERM);
    sigaddset(&set, SIGHUP);
    pthread_sigmask(SIG_BLOCK, &set, NULL);
    signal(SIGPIPE, SIG_IGN);

    cbd_server *srv;
    if (cbd_server_start(&cfg, &srv, msg, sizeof msg)) {
        fprintf(stderr, "cagebindd: %s\n", msg);
        return 1;
    }
    if (!cfg.quiet) {
        int v6 = strchr(cfg.listen_host, ':') != NULL;
        printf("listening on %s://%s%s%s:%d\n", cfg.tls_cert[0] ? "https" : "http",
               v6 ? "[" : "", cfg.listen_host, v6 ? "]" : "", cbd_server_port(srv));
        fflush(stdout);
    }
    int sig = 0;
    while (sigwait(&set, &sig) == 0 && sig == SIGHUP)
        if (cbd_server_reload_tokens(srv, msg, sizeof msg))
            cbd_log(CBD_LOG_ERROR,
                    "msg=\"tokens not reloaded; the old ones stay\" error=\"%s\"", msg);
    cbd_log(CBD_LOG_INFO, "msg=\"stopping\" signal=%d", sig);
    cbd_server_stop(srv);
    cbd_log(CBD_LOG_INFO, "msg=\"stopped\"");
    return 0;
}
