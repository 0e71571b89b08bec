/* A kill at a moment chosen from the writer's own progress, for tests/apps/test_kill.cpp: loaded
 * into fjdem with LD_PRELOAD, it counts the writes (pwrite, write) to the file whose path ends in
 * FJDEM_KILL_FILE and, at the FJDEM_KILL_AT_WRITE-th, writes the first half of its bytes and
 * raises SIGKILL: a kill inside a flush, with the write it was doing torn. FJDEM_KILL_AT_RENAME
 * kills just before the FJDEM_KILL_AT_RENAME_COUNT-th (default first) rename(2) onto a path ending
 * in it (a checkpoint being put in place).
 * FJDEM_KILL_COUNT names a file that receives the count of matching writes at exit, to choose
 * moments from. Test-only; nothing in fjdem knows of it. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/types.h>
#include <unistd.h>

static long writes_seen = 0, renames_seen = 0;

static int ends_with(const char* text, const char* end) {
  const size_t n = strlen(text), m = strlen(end);
  return n >= m && strcmp(text + n - m, end) == 0;
}

static int matches(int fd) {
  const char* want = getenv("FJDEM_KILL_FILE");
  if (!want || !*want) return 0;
  char link[64], path[4096];
  snprintf(link, sizeof link, "/proc/self/fd/%d", fd);
  const ssize_t n = readlink(link, path, sizeof path - 1);
  if (n <= 0) return 0;
  path[n] = '\0';
  return ends_with(path, want);
}

static void write_count(void) {
  const char* file = getenv("FJDEM_KILL_COUNT");
  if (!file) return;
  FILE* f = fopen(file, "w");
  if (!f) return;
  fprintf(f, "%ld\n", writes_seen);
  fclose(f);
}

__attribute__((constructor)) static void start(void) { atexit(write_count); }

/* 1 when this write is the one to die in; *torn is then the bytes to write first. */
static int dies_here(int fd, size_t count, size_t* torn) {
  if (!matches(fd)) return 0;
  ++writes_seen;
  const char* at = getenv("FJDEM_KILL_AT_WRITE");
  if (!at || atol(at) != writes_seen) return 0;
  *torn = count / 2;
  return 1;
}

ssize_t pwrite(int fd, const void* buffer, size_t count, off_t offset) {
  static ssize_t (*real)(int, const void*, size_t, off_t) = NULL;
  if (!real) real = (ssize_t(*)(int, const void*, size_t, off_t))dlsym(RTLD_NEXT, "pwrite");
  size_t torn = 0;
  if (dies_here(fd, count, &torn)) {
    if (torn) real(fd, buffer, torn, offset);
    raise(SIGKILL);
  }
  return real(fd, buffer, count, offset);
}

ssize_t pwrite64(int fd, const void* buffer, size_t count, off_t offset) { return pwrite(fd, buffer, count, offset); }

ssize_t write(int fd, const void* buffer, size_t count) {
  static ssize_t (*real)(int, const void*, size_t) = NULL;
  if (!real) real = (ssize_t(*)(int, const void*, size_t))dlsym(RTLD_NEXT, "write");
  size_t torn = 0;
  if (dies_here(fd, count, &torn)) {
    if (torn) real(fd, buffer, torn);
    raise(SIGKILL);
  }
  return real(fd, buffer, count);
}

int rename(const char* from, const char* to) {
  static int (*real)(const char*, const char*) = NULL;
  if (!real) real = (int (*)(const char*, const char*))dlsym(RTLD_NEXT, "rename");
  const char* at = getenv("FJDEM_KILL_AT_RENAME");
  const char* count = getenv("FJDEM_KILL_AT_RENAME_COUNT");
  if (at && *at && ends_with(to, at) && ++renames_seen == (count ? atol(count) : 1)) raise(SIGKILL);
  return real(from, to);
}
