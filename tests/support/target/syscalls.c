/* fogen bare-metal harness: newlib system-call stubs over semihosting.
 *
 * stdout and stderr go to the semihosting console (":tt" opened "w" and
 * "a"), which QEMU writes to its own stdout. exit() -> _exit() leaves QEMU
 * with the program's status (SYS_EXIT_EXTENDED). Files, stdin and time
 * are not supported; _sbrk serves malloc from the gap between .bss and
 * the stack.
 */
#include <errno.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>
#include <sys/stat.h>

#include "fogen_target.h"
#include "semihost.h"

int _write(int fd, const char *buf, int len);
int _read(int fd, char *buf, int len);
int _open(const char *path, int flags, int mode);
int _close(int fd);
int _fstat(int fd, struct stat *st);
int _isatty(int fd);
int _lseek(int fd, int offset, int whence);
void *_sbrk(ptrdiff_t incr);
void _exit(int status) __attribute__((noreturn));
int _kill(int pid, int sig);
int _getpid(void);
void _init(void);
void _fini(void);

extern char __heap_start__[];
extern char __heap_end__[];

/* Semihosting handles for stdout/stderr; -1 = not opened yet, -2 = the
 * host refused (fall back to SYS_WRITE0). */
static int32_t fgt_console[3] = { -1, -1, -1 };

static int32_t fgt_console_handle(int fd)
{
    if (fgt_console[fd] == -1) {
        uint32_t block[3];
        block[0] = (uint32_t)(uintptr_t)":tt";
        block[1] = (fd == 2) ? 8u : 4u; /* "a" = stderr, "w" = stdout */
        block[2] = 3u;                  /* strlen(":tt") */
        int32_t h = fgt_semihost(FGT_SYS_OPEN, block);
        fgt_console[fd] = (h < 0) ? -2 : h;
    }
    return fgt_console[fd];
}

static void fgt_write0_chunks(const char *buf, int len)
{
    char chunk[65];
    while (len > 0) {
        int n = len < 64 ? len : 64;
        memcpy(chunk, buf, (size_t)n);
        chunk[n] = '\0';
        (void)fgt_semihost(FGT_SYS_WRITE0, chunk);
        buf += n;
        len -= n;
    }
}

int _write(int fd, const char *buf, int len)
{
    if (fd != 1 && fd != 2) {
        errno = EBADF;
        return -1;
    }
    if (len <= 0) {
        return 0;
    }
    int32_t h = fgt_console_handle(fd);
    if (h < 0) {
        fgt_write0_chunks(buf, len);
        return len;
    }
    uint32_t block[3];
    block[0] = (uint32_t)h;
    block[1] = (uint32_t)(uintptr_t)buf;
    block[2] = (uint32_t)len;
    int32_t not_written = fgt_semihost(FGT_SYS_WRITE, block);
    if (not_written < 0 || not_written > len) {
        errno = EIO;
        return -1;
    }
    return len - not_written;
}

int _read(int fd, char *buf, int len)
{
    (void)fd;
    (void)buf;
    (void)len;
    return 0; /* no stdin: always end of file */
}

int _open(const char *path, int flags, int mode)
{
    (void)path;
    (void)flags;
    (void)mode;
    errno = ENOSYS;
    return -1;
}

int _close(int fd)
{
    (void)fd;
    return 0;
}

int _fstat(int fd, struct stat *st)
{
    (void)fd;
    memset(st, 0, sizeof *st);
    st->st_mode = S_IFCHR; /* character device: line-buffered stdio */
    return 0;
}

int _isatty(int fd)
{
    return fd >= 0 && fd <= 2;
}

int _lseek(int fd, int offset, int whence)
{
    (void)fd;
    (void)offset;
    (void)whence;
    errno = ESPIPE;
    return -1;
}

void *_sbrk(ptrdiff_t incr)
{
    static char *brk = NULL;
    if (brk == NULL) {
        brk = __heap_start__;
    }
    if (incr > __heap_end__ - brk || incr < __heap_start__ - brk) {
        errno = ENOMEM;
        return (void *)-1;
    }
    char *prev = brk;
    brk += incr;
    return prev;
}

void _exit(int status)
{
    fgt_semihost_exit(status);
}

int _kill(int pid, int sig)
{
    (void)pid;
    /* raise()/abort(): stop like a host process killed by `sig` (status
     * 128 + sig). stdio is not flushed, as on the host. */
    char msg[] = "\nFGT SIGNAL 000, exiting\n";
    unsigned s = (unsigned)sig % 1000u;
    msg[12] = (char)('0' + s / 100u);
    msg[13] = (char)('0' + s / 10u % 10u);
    msg[14] = (char)('0' + s % 10u);
    (void)fgt_semihost(FGT_SYS_WRITE0, msg);
    fgt_semihost_exit(128 + sig);
}

int _getpid(void)
{
    return 1;
}

void _init(void)
{
}

void _fini(void)
{
}
