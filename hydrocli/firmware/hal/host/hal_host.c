/* The host build's HAL: Linux, the link on a pty or a TCP socket, the timer on
 * CLOCK_MONOTONIC, and the plant model (src/plant.c) in the loop behind the ADC and the
 * valve output.  Fault switches (--fault KIND@T[:ARG], T in seconds of device time) inject
 * what a bench can do to a device: link faults in hal_tap_frame, sensor faults in
 * hal_adc_read, board faults in hal_self_check, a slow crystal in hal_micros.
 *
 *   hydrocli-fw-host --pty                 prints the pty path, e.g. /dev/pts/3
 *   hydrocli-fw-host --tcp 127.0.0.1:5555  prints socket://127.0.0.1:5555 (port 0: any)
 */
#define _GNU_SOURCE
#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "control.h"
#include "firmware.h"
#include "frame.h"
#include "hal.h"
#include "hydrocli_config.h"
#include "plant.h"

#define MAX_FAULTS 16

typedef struct {
    char kind[16];
    double at, arg;
    int has_arg;
    double budget;
} fault_t;

static fault_t faults[MAX_FAULTS];
static int n_faults;
static int link_fd = -1, listen_fd = -1, slave_fd = -1, lost, stalled;
static plant_t plant;
static double period = 1e-3, h_step = 1e-3, valve_volts, t_run0;
static int n_sub = 1;
static long ticks = -1; /* tick index of the last hal_adc_read in this run */
static double stuck_force = NAN;
static const double plant_par[PLANT_NPAR] = HYDROCLI_PLANT_PARAMS;
static const double plant_s0[PLANT_NSTATE] = HYDROCLI_PLANT_STATE0;
static const double sensor_gain[4] = HYDROCLI_SENSOR_GAIN;
static const double sensor_offset[4] = HYDROCLI_SENSOR_OFFSET;

/* ------------------------------------------------------------------ faults */
static fault_t *active(const char *kind, double t)
{
    for (int i = 0; i < n_faults; i++)
        if (!strcmp(faults[i].kind, kind) && t >= faults[i].at - 1e-12)
            return &faults[i];
    return NULL;
}

static int parse_fault(const char *text)
{
    if (n_faults == MAX_FAULTS)
        return -1;
    fault_t *f = &faults[n_faults];
    const char *at = strchr(text, '@');
    if (!at || at - text >= (long)sizeof f->kind)
        return -1;
    memset(f, 0, sizeof *f);
    memcpy(f->kind, text, (size_t)(at - text));
    char *end;
    f->at = strtod(at + 1, &end);
    if (*end == ':') {
        f->arg = strtod(end + 1, &end);
        f->has_arg = 1;
    }
    if (*end)
        return -1;
    n_faults++;
    return 0;
}

static void reset_budgets(void)
{
    for (int i = 0; i < n_faults; i++)
        faults[i].budget = faults[i].has_arg ? faults[i].arg : (strcmp(faults[i].kind, "slow") ? 10 : 3);
}

static int spend(fault_t *f)
{
    if (!f || f->budget <= 0)
        return 0;
    f->budget -= 1;
    return 1;
}

/* ------------------------------------------------------------------ clock */
static double real_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Device seconds: real time, unless a "crystal" fault makes the device's oscillator run at
 * ARG x its nominal frequency from START + T on (the stamps then claim the nominal rate). */
static double device_now(void)
{
    double t = real_now();
    fault_t *c = NULL;
    for (int i = 0; i < n_faults; i++)
        if (!strcmp(faults[i].kind, "crystal"))
            c = &faults[i];
    if (!c || t_run0 == 0.0 || t < t_run0 + c->at)
        return t;
    double switch_at = t_run0 + c->at;
    return switch_at + (t - switch_at) * (c->has_arg ? c->arg : 0.5);
}

uint32_t hal_micros(void) { return (uint32_t)(uint64_t)(device_now() * 1e6); }

/* ------------------------------------------------------------------ link */
static void accept_client(void)
{
    if (listen_fd < 0 || link_fd >= 0)
        return;
    int fd = accept(listen_fd, NULL, NULL);
    if (fd < 0)
        return;
    int one = 1;
    setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    fcntl(fd, F_SETFL, O_NONBLOCK);
    link_fd = fd;
    stalled = 0;
}

static void drop_link(void)
{
    if (listen_fd >= 0 && link_fd >= 0) {
        close(link_fd);
        link_fd = -1;
    }
    lost = 1;
}

void hal_idle(uint32_t until_us, int tx_pending)
{
    struct pollfd p[2];
    int n = 0;
    int32_t wait = (int32_t)(until_us - hal_micros());
    if (wait < 0)
        wait = 0;
    if (link_fd >= 0) {
        p[n].fd = link_fd;
        p[n++].events = (short)(POLLIN | (tx_pending && !stalled ? POLLOUT : 0));
    } else if (listen_fd >= 0) {
        p[n].fd = listen_fd;
        p[n++].events = POLLIN;
    }
    struct timespec ts = {wait / 1000000, (long)(wait % 1000000) * 1000};
    ppoll(p, (nfds_t)n, &ts, NULL);
    accept_client();
}

size_t hal_uart_read(uint8_t *buf, size_t n)
{
    accept_client();
    if (link_fd < 0)
        return 0;
    ssize_t r = read(link_fd, buf, n);
    if (r > 0)
        return (size_t)r;
    if (r == 0 || (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR && errno != EIO))
        drop_link();
    return 0;
}

size_t hal_uart_write(const uint8_t *buf, size_t n)
{
    if (stalled)
        return n; /* the stall fault: nothing leaves the device any more */
    if (link_fd < 0)
        return n; /* nobody listening: the bytes are gone */
    ssize_t w = write(link_fd, buf, n);
    if (w < 0) {
        if (errno == EPIPE || errno == ECONNRESET)
            drop_link();
        return 0;
    }
    return (size_t)w;
}

int hal_link_lost(void)
{
    int was = lost;
    lost = 0;
    return was;
}

/* ------------------------------------------------------------------ plant and sensors */
void hal_run_start(double p)
{
    period = p;
    n_sub = (int)ceil(period / HYDROCLI_PLANT_DT_MAX - 1e-9);
    if (n_sub < 1)
        n_sub = 1;
    h_step = period / n_sub;
    memcpy(plant.par, plant_par, sizeof plant.par);
    memcpy(plant.s, plant_s0, sizeof plant.s);
    ticks = -1;
    stuck_force = NAN;
    t_run0 = real_now();
    reset_budgets();
}

void hal_adc_read(double volts[4])
{
    double v[4];
    ticks++;
    if (ticks > 0)
        plant_advance(&plant, valve_volts, h_step, n_sub);
    plant_read(&plant, v);
    double t = (double)ticks * period;
    fault_t *f;
    if ((f = active("stuck", t))) {
        if (isnan(stuck_force))
            stuck_force = f->has_arg ? f->arg : v[0];
        v[0] = stuck_force;
    }
    if ((f = active("overshoot", t)))
        v[0] = f->has_arg ? f->arg : 1.26 * HYDROCLI_FORCE_RANGE; /* 1.2 x the default limit */
    if ((f = active("nan", t))) {
        int c = f->has_arg ? (int)f->arg : 1;
        v[c < 1 ? 1 : (c > 3 ? 3 : c)] = NAN;
    }
    if ((f = active("range", t)))
        v[1] = f->has_arg ? f->arg : -5e6;
    for (int i = 0; i < 4; i++)
        volts[i] = (v[i] - sensor_offset[i]) / sensor_gain[i];
}

static int valve_on;

void hal_valve_write(double volts) { valve_volts = valve_on ? volts : 0.0; }

void hal_valve_enable(int on)
{
    valve_on = on;
    if (!on)
        valve_volts = 0.0; /* the relay holds the amplifier input at 0 V */
}

int hal_self_check(void)
{
    double t = (double)ticks * period;
    fault_t *f = active("fault", t);
    if (f && f->budget > 0) {
        f->budget = 0;
        return f->has_arg ? (int)f->arg : 4;
    }
    if (spend(active("slow", t))) {
        double until = real_now() + 1.5 * period;
        while (real_now() < until) {
        }
    }
    return 0;
}

/* ------------------------------------------------------------------ link faults */
size_t hal_tap_frame(uint8_t *frame, size_t len, size_t room, uint8_t type)
{
    if (type != MSG_SAMPLE && type != MSG_DSAMPLE)
        return len;
    size_t h = frame[1] == 0x5B ? 9 : 7;
    uint32_t seq = (uint32_t)frame[h] | ((uint32_t)frame[h + 1] << 8) |
                   ((uint32_t)frame[h + 2] << 16) | ((uint32_t)frame[h + 3] << 24);
    double t = seq * period;
    fault_t *f;
    if (active("stall", t))
        stalled = 1;
    if ((f = active("disconnect", t))) {
        stalled = 1;
        if (listen_fd >= 0 && link_fd >= 0) {
            close(link_fd);
            link_fd = -1;
        } else if (link_fd >= 0) {
            close(link_fd);
            link_fd = -1;
            if (slave_fd >= 0)
                close(slave_fd);
            slave_fd = -1;
        }
        return 0;
    }
    if ((f = active("loss", t))) {
        long every = lround(1.0 / (f->has_arg ? f->arg : 0.5));
        if (every < 1 || seq % (uint32_t)every == 0)
            return 0;
    }
    if (spend(active("drop", t)))
        return 0;
    if (spend(active("crc", t))) {
        frame[len - 1] ^= 0xFF;
        return len;
    }
    if (spend(active("truncate", t)))
        return len / 2;
    if (spend(active("fakelen", t))) {
        frame[5] ^= 0x04; /* another plausible length */
        return len;
    }
    if ((f = active("garbage", t)) && f->budget > 0 && len + 64 <= room) {
        f->budget -= 1;
        memmove(frame + 64, frame, len);
        for (int i = 0; i < 64; i++)
            frame[i] = (uint8_t)(0x11 * i + 3);
        frame[10] = 0xA5; /* a fake sync and type */
        frame[11] = 0x5A;
        frame[12] = MSG_SAMPLE;
        return len + 64;
    }
    return len;
}

/* ------------------------------------------------------------------ setup */
static int open_pty(void)
{
    int m = posix_openpt(O_RDWR | O_NOCTTY);
    if (m < 0 || grantpt(m) || unlockpt(m))
        return -1;
    const char *name = ptsname(m);
    slave_fd = open(name, O_RDWR | O_NOCTTY);
    struct termios t;
    if (slave_fd < 0 || tcgetattr(slave_fd, &t))
        return -1;
    cfmakeraw(&t);
    tcsetattr(slave_fd, TCSANOW, &t);
    fcntl(m, F_SETFL, O_NONBLOCK);
    link_fd = m;
    printf("%s\n", name);
    return 0;
}

static int open_tcp(const char *addr)
{
    char host[64];
    const char *colon = strrchr(addr, ':');
    if (!colon || colon - addr >= (long)sizeof host)
        return -1;
    memcpy(host, addr, (size_t)(colon - addr));
    host[colon - addr] = 0;
    struct sockaddr_in sa;
    memset(&sa, 0, sizeof sa);
    sa.sin_family = AF_INET;
    sa.sin_port = htons((uint16_t)atoi(colon + 1));
    if (inet_pton(AF_INET, host, &sa.sin_addr) != 1)
        return -1;
    listen_fd = socket(AF_INET, SOCK_STREAM, 0);
    int one = 1;
    setsockopt(listen_fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    if (bind(listen_fd, (struct sockaddr *)&sa, sizeof sa) || listen(listen_fd, 1))
        return -1;
    socklen_t n = sizeof sa;
    getsockname(listen_fd, (struct sockaddr *)&sa, &n);
    fcntl(listen_fd, F_SETFL, O_NONBLOCK);
    printf("socket://%s:%u\n", host, (unsigned)ntohs(sa.sin_port));
    return 0;
}

/* Parse the tuned controllers of the config header with the device's own parser. */
static int check_tuned(void)
{
    static const uint8_t payloads[][HYDROCLI_TUNED_MAX] = HYDROCLI_TUNED_PAYLOADS;
    static const unsigned sizes[] = HYDROCLI_TUNED_SIZES;
    static const char *const names[] = HYDROCLI_TUNED_NAMES;
    int bad = 0;
    for (int i = 0; i < HYDROCLI_TUNED_COUNT; i++) {
        ctrl_settings_t c;
        int err = ctrl_parse(&c, payloads[i], (uint16_t)sizes[i]);
        printf("%s: %s", names[i], err ? "bad payload" : (c.kind == CTRL_PID ? "PID" : "BP-PID"));
        if (!err)
            printf(" hidden %u delay %u\n", (unsigned)c.hidden, (unsigned)c.delay);
        else
            printf("\n");
        bad |= err;
    }
    return bad ? 1 : 0;
}

static int usage(void)
{
    fprintf(stderr, "usage: hydrocli-fw-host (--pty | --tcp HOST:PORT) [--fault KIND@T[:ARG]]...\n"
                    "       hydrocli-fw-host --check-tuned\n");
    return 2;
}

int main(int argc, char **argv)
{
    int ok = -1;
    signal(SIGPIPE, SIG_IGN);
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--check-tuned"))
            return check_tuned();
        if (!strcmp(argv[i], "--pty"))
            ok = open_pty();
        else if (!strcmp(argv[i], "--tcp") && i + 1 < argc)
            ok = open_tcp(argv[++i]);
        else if (!strcmp(argv[i], "--fault") && i + 1 < argc) {
            if (parse_fault(argv[++i])) {
                fprintf(stderr, "bad fault switch %s (KIND@T[:ARG])\n", argv[i]);
                return 2;
            }
        } else
            return usage();
    }
    if (ok) {
        if (ok != -1 || argc > 1)
            fprintf(stderr, "cannot open the link\n");
        return usage();
    }
    fflush(stdout);
    reset_budgets();
    fw_run();
    return 0;
}
