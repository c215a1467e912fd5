// snell-peak-rss OUT CMD [ARGS...]: run CMD and write its peak resident set
// size in bytes (wait4's ru_maxrss) to the file OUT; exits with CMD's status.
//
// A process's ru_maxrss includes what it held before exec, so a command
// forked straight from the Python harness (hundreds of MB of numpy and images)
// reports the harness's size. Forked from this small program, it reports its own.
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: snell-peak-rss OUT CMD [ARGS...]\n");
    return 2;
  }
  const pid_t pid = fork();
  if (pid < 0) return 2;
  if (pid == 0) {
    execvp(argv[2], argv + 2);
    std::perror("snell-peak-rss: exec");
    _exit(127);
  }
  int status = 0;
  rusage usage{};
  if (wait4(pid, &status, 0, &usage) < 0) return 2;
  if (FILE* f = std::fopen(argv[1], "w")) {
    std::fprintf(f, "%ld\n", usage.ru_maxrss * 1024L);
    std::fclose(f);
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}
