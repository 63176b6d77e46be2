// FRI interop probe: KUKA FRI Client SDK client (ClientApplication + LBRClient defaults) that
// logs session state and quality; built by scripts/interop_fri against an SDK built outside the
// repository. Exit 0 when it saw MONITORING_READY with quality GOOD or better. Its window of
// argv[1] seconds starts when the first datagram arrives (the first step() returns), so a
// controller that starts late under load does not eat into it.
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include "friLBRClient.h"
#include "friUdpConnection.h"
#include "friClientApplication.h"
using namespace KUKA::FRI;
static const char* S[] = {"IDLE","MONITORING_WAIT","MONITORING_READY","COMMANDING_WAIT","COMMANDING_ACTIVE"};
static const char* Q[] = {"POOR","FAIR","GOOD","EXCELLENT"};
class Probe : public LBRClient {
public:
  int steps = 0; int best_state = 0; int best_quality = 0; int ready_good = 0;
  void onStateChange(ESessionState o, ESessionState n) override {
    printf("SDK client: state %s -> %s (quality %s)\n", S[o], S[n], Q[robotState().getConnectionQuality()]);
    fflush(stdout);
  }
  void monitor() override {
    LBRClient::monitor(); steps++;
    int s = robotState().getSessionState(); int q = robotState().getConnectionQuality();
    if (s > best_state) best_state = s;
    if (q > best_quality) best_quality = q;
    if (s == MONITORING_READY && q >= GOOD) ready_good++;
  }
  void waitForCommand() override { LBRClient::waitForCommand(); steps++; }
  void command() override { LBRClient::command(); steps++; }
};
int main(int argc, char** argv) {
  double seconds = argc > 1 ? atof(argv[1]) : 3.0;
  Probe client; UdpConnection connection; ClientApplication app(connection, client);
  app.connect(30200, NULL);
  bool ok = app.step();   // blocks until the first datagram (the script bounds it with timeout)
  time_t end = time(NULL) + (time_t)seconds;
  printf("SDK client: first datagram received, window of %g s starts\n", seconds);
  fflush(stdout);
  while (time(NULL) < end) { ok = app.step(); if (!ok) { printf("SDK client: step failed\n"); }
    if (client.robotState().getSessionState() == IDLE && client.best_state >= 2) break; }
  app.disconnect();
  printf("SDK client summary: cycles %d, best state %s, best quality %s, cycles in MONITORING_READY with >= GOOD %d\n",
         client.steps, S[client.best_state], Q[client.best_quality], client.ready_good);
  return client.ready_good > 0 ? 0 : 1;
}
