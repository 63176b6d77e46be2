package pegimp.sunrise;

import java.util.Locale;

/**
 * A motion-free executor for checking the robot side on a PC: it runs the real
 * {@link TrialSequence} (same steps, same stop rules, same lift bound) against a simulated arm
 * on a virtual clock, and appends the sequence's journal to each RESULT. It never touches a
 * robot. Faults can be injected at any step: an abort, a motion error, an excessive force.
 */
public final class DryRunExecutor implements TrialExecutor {

    /** Same rate as the robot application's sampler. */
    static final double SAMPLE_RATE_HZ = 200.0;
    private static final long SAMPLE_NS = (long) (1e9 / SAMPLE_RATE_HZ);
    /** Share of the trial time each motion takes (the 200 ms contact pause comes on top). */
    private static final double[] SHARE = {0.15, 0.1, 0.1, 0.1, 0.35, 0.1, 0.1};
    /** Dry-run geometry, mm: TCP before the trial, start pose z, depth the insertion reaches. */
    static final double[] PARK_MM = {0.0, 0.0, -120.0};
    static final double START_Z_MM = -150.0;
    static final double INSERT_DEPTH_MM = 20.0;

    private final double durationS;
    private final double timeScale;
    private final TrialSequence.Step abortAt;
    private final TrialSequence.Step failAt;
    private final TrialSequence.Step forceAt;

    public DryRunExecutor(double durationS, double timeScale, TrialSequence.Step abortAt,
                          TrialSequence.Step failAt, TrialSequence.Step forceAt) {
        this.durationS = durationS;
        this.timeScale = timeScale;
        this.abortAt = abortAt;
        this.failAt = failAt;
        this.forceAt = forceAt;
    }

    @Override
    public String rotDampingMode() {
        return "fixed";
    }

    @Override
    public Outcome execute(Protocol.TrialSpec spec, SampleSink sink, AbortFlag abort)
            throws Exception {
        DryArm arm = new DryArm(abort);
        TrialSequence sequence = new TrialSequence(arm);
        Outcome result = sequence.run(spec, sink, abort);
        String detail = result.detail + (result.detail.length() > 0 ? "; " : "") + "dry run: "
                + sequence.journal();
        return new Outcome(result.outcome, result.depthM, result.finalZM, result.durationS,
                result.breakCondition, detail);
    }

    /** A simulated arm: straight-line motions on a virtual clock, samples every 5 ms. */
    private final class DryArm implements TrialSequence.Arm {
        private final AbortFlag abort;
        private long clockNs;
        private double[] tcp = PARK_MM.clone();
        private double force;
        private SampleSink sink;
        private long startedNs;
        private long nextSampleNs;
        private DryMotion current;

        DryArm(AbortFlag abort) {
            this.abort = abort;
        }

        @Override
        public TrialSequence.Motion start(TrialSequence.Step step, Protocol.TrialSpec spec,
                                          double liftMm) {
            if (step == abortAt) {
                abort.raise();  // as if the PC sent ABORT when this step began
            }
            double[] to = tcp.clone();
            String fired = null;
            switch (step) {
                case PTP:
                    to = new double[] {0.0, 0.0, START_Z_MM};
                    break;
                case APPROACH:
                    to[2] -= TrialSequence.APPROACH_MM;
                    break;
                case CONTACT:
                    for (int i = 0; i < 3; i++) {
                        to[i] += TrialSequence.SLIDE_MM[i];
                    }
                    fired = "contact force " + TrialSequence.CONTACT_FORCE_N + " N (dry run)";
                    break;
                case ALIGN:
                    to = alignGoalMm();
                    break;
                case INSERT:
                    to[2] -= INSERT_DEPTH_MM;
                    fired = "insert force " + TrialSequence.INSERT_FORCE_N + " N (dry run)";
                    break;
                case HOLD:
                    break;
                case LIFT:
                    to[2] += liftMm;
                    break;
                default:
                    throw new IllegalArgumentException("unknown step " + step);
            }
            force = 0.0;  // each motion starts free of contact in the dry run
            long lengthNs = (long) (durationS * SHARE[step.ordinal()] * 1e9);
            current = new DryMotion(step, tcp.clone(), to, clockNs, Math.max(lengthNs, 1),
                    fired);
            return current;
        }

        @Override
        public double[] tcpMm() {
            return tcp.clone();
        }

        @Override
        public double forceN() {
            return force;
        }

        @Override
        public double[] alignGoalMm() {
            return new double[] {TrialSequence.SLIDE_MM[0], TrialSequence.SLIDE_MM[1],
                START_Z_MM - TrialSequence.APPROACH_MM + TrialSequence.SLIDE_MM[2]
                    - TrialSequence.ALIGN_LOWER_MM};
        }

        @Override
        public TrialSequence.Sampler startSampler(SampleSink target, long started) {
            sink = target;
            startedNs = started;
            nextSampleNs = started;
            emitDue();
            return new TrialSequence.Sampler() {
                @Override
                public void finish() {
                    sink = null;
                }
            };
        }

        @Override
        public void sleep(long ms) throws InterruptedException {
            if (timeScale > 0.0) {
                long real = (long) (ms * timeScale);
                if (real > 0) {
                    Thread.sleep(real);
                }
            }
            clockNs += ms * 1000000L;
            if (current != null) {
                current.advance();
            }
            emitDue();
        }

        /** Stream the samples due up to the virtual clock. */
        private void emitDue() {
            while (sink != null && nextSampleNs <= clockNs) {
                double t = (nextSampleNs - startedNs) / 1e9;
                double fz = current == null ? 0.0 : current.forceZ();
                sink.sample(t, 0.0, 0.0, fz, 0.6 * Math.sin(2.0 * Math.PI * 4.5 * t), 0.0, 0.0,
                        tcp[2] / 1000.0);
                nextSampleNs += SAMPLE_NS;
            }
        }

        @Override
        public long elapsedNs(long started) {
            return clockNs - started;
        }

        @Override
        public long nowNs() {
            return clockNs;
        }

        /** One straight-line motion from {@code from} to {@code to}. */
        private final class DryMotion implements TrialSequence.Motion {
            private final TrialSequence.Step step;
            private final double[] from;
            private final double[] to;
            private final long startNs;
            private final long lengthNs;
            private final String fired;
            private boolean cancelled;
            private String error;

            DryMotion(TrialSequence.Step step, double[] from, double[] to, long startNs,
                      long lengthNs, String fired) {
                this.step = step;
                this.from = from;
                this.to = to;
                this.startNs = startNs;
                this.lengthNs = lengthNs;
                this.fired = fired;
            }

            double progress() {
                return Math.min(1.0, (clockNs - startNs) / (double) lengthNs);
            }

            void advance() {
                if (cancelled || error != null) {
                    return;  // the arm holds where it stopped
                }
                double s = progress();
                for (int i = 0; i < 3; i++) {
                    tcp[i] = from[i] + s * (to[i] - from[i]);
                }
                force = step == forceAt && s >= 0.5 ? 2.0 * RobotLimits.MAX_FORCE_N
                        : Math.abs(forceZ());
                if (step == failAt && s >= 0.5) {
                    error = "dry run: injected motion error in " + step.name().toLowerCase();
                }
            }

            double forceZ() {
                if (step == TrialSequence.Step.INSERT) {
                    return -TrialSequence.INSERT_FORCE_N * progress();
                }
                return step == TrialSequence.Step.CONTACT ? -TrialSequence.CONTACT_FORCE_N
                        * progress() : 0.0;
            }

            @Override
            public boolean isFinished() {
                return error == null && (cancelled || clockNs - startNs >= lengthNs);
            }

            @Override
            public String error() {
                return error;
            }

            @Override
            public void cancel() {
                cancelled = true;
            }

            @Override
            public String firedBreak() {
                return fired;
            }
        }
    }

    private static TrialSequence.Step step(String name) {
        return name == null ? null : TrialSequence.Step.valueOf(name.toUpperCase(Locale.ROOT));
    }

    /**
     * A simulated FRI monitoring session for the dry run (no UDP): MONITORING_WAIT with quality
     * POOR for {@code readyAfterMs}, then MONITORING_READY with GOOD. {@code failure} non-null
     * makes opening fail with that message.
     */
    static FriReport.Opener dryFri(final long openMs, final long readyAfterMs,
                                   final String failure) {
        return new FriReport.Opener() {
            @Override
            public FriReport.Session open(FriSettings settings) throws Exception {
                Thread.sleep(openMs);
                if (failure != null) {
                    throw new IllegalStateException(failure);
                }
                final long opened = System.nanoTime();
                return new FriReport.Session() {
                    private boolean ready() {
                        return System.nanoTime() - opened >= readyAfterMs * 1000000L;
                    }

                    @Override
                    public boolean await(int seconds) throws InterruptedException {
                        long limit = opened + seconds * 1000000000L;
                        while (!ready() && System.nanoTime() < limit) {
                            Thread.sleep(10);
                        }
                        return ready();
                    }

                    @Override
                    public String state() {
                        return ready() ? "MONITORING_READY" : "MONITORING_WAIT";
                    }

                    @Override
                    public String quality() {
                        return ready() ? "GOOD" : "POOR";
                    }

                    @Override
                    public void close() {
                        System.out.println("dry-run FRI: session.close()");
                        System.out.flush();
                    }
                };
            }
        };
    }

    /**
     * Serve the protocol without a robot. Options (all optional): {@code --bind ADDRESS}
     * (127.0.0.1), {@code --port N} (30001; 0 picks one), {@code --duration S} (1.0, virtual
     * trial time), {@code --time-scale X} (0: as fast as possible), {@code --client-timeout S},
     * {@code --handshake-timeout S}, {@code --write-timeout S}, {@code --abort-at STEP},
     * {@code --fail-at STEP}, {@code --force-at STEP}; a simulated FRI session (no UDP) with
     * {@code --fri-client-ip IP} ({@code --fri-send-period-ms N} 5, {@code --fri-port N} 30200,
     * {@code --fri-open-s S} 0, {@code --fri-ready-after-s S} 0.5, {@code --fri-fail TEXT}: opening
     * fails). The secret comes from the environment (PEGIMP_SUNRISE_SECRET_FILE or
     * PEGIMP_SUNRISE_SECRET), never from the command line. SIGTERM closes the FRI session.
     */
    public static void main(String[] args) throws Exception {
        RobotLimits.check();
        TrialServer.Config config = new TrialServer.Config();
        config.appName = "PegimpDryRun";
        double duration = 1.0;
        double scale = 0.0;
        String abortAt = null;
        String failAt = null;
        String forceAt = null;
        String friIp = null;
        int friPeriod = 5;
        int friPort = FriSettings.MIN_PORT;
        double friOpenS = 0.0;
        double friReadyS = 0.5;
        String friFail = null;
        for (int i = 0; i + 1 < args.length; i += 2) {
            String key = args[i];
            String value = args[i + 1];
            if (key.equals("--bind")) {
                config.bindAddress = value;
            } else if (key.equals("--port")) {
                config.port = Integer.parseInt(value);
            } else if (key.equals("--duration")) {
                duration = Double.parseDouble(value);
            } else if (key.equals("--time-scale")) {
                scale = Double.parseDouble(value);
            } else if (key.equals("--client-timeout")) {
                config.clientTimeoutMs = (long) (Double.parseDouble(value) * 1000.0);
            } else if (key.equals("--handshake-timeout")) {
                config.handshakeTimeoutMs = (long) (Double.parseDouble(value) * 1000.0);
            } else if (key.equals("--write-timeout")) {
                config.writeTimeoutMs = (long) (Double.parseDouble(value) * 1000.0);
            } else if (key.equals("--abort-at")) {
                abortAt = value;
            } else if (key.equals("--fail-at")) {
                failAt = value;
            } else if (key.equals("--force-at")) {
                forceAt = value;
            } else if (key.equals("--fri-client-ip")) {
                friIp = value;
            } else if (key.equals("--fri-send-period-ms")) {
                friPeriod = Integer.parseInt(value);
            } else if (key.equals("--fri-port")) {
                friPort = Integer.parseInt(value);
            } else if (key.equals("--fri-open-s")) {
                friOpenS = Double.parseDouble(value);
            } else if (key.equals("--fri-ready-after-s")) {
                friReadyS = Double.parseDouble(value);
            } else if (key.equals("--fri-fail")) {
                friFail = value;
            } else {
                throw new IllegalArgumentException("unknown option " + key);
            }
        }
        config.secret = Protocol.secretFromEnvironment();
        final FriReport fri = new FriReport(FriSettings.of(friIp, friPeriod, friPort,
                FriSettings.MIN_PORT));
        config.fri = fri;
        final TrialServer.Log log = new TrialServer.Log() {
            @Override
            public void info(String message) {
                System.out.println(message);
                System.out.flush();
            }

            @Override
            public void warn(String message) {
                System.err.println(message);
                System.err.flush();
            }
        };
        final TrialServer server = new TrialServer(config, new DryRunExecutor(duration, scale,
                step(abortAt), step(failAt), step(forceAt)), log);
        Runtime.getRuntime().addShutdownHook(new Thread("pegimp-dry-run-stop") {
            @Override
            public void run() {
                closeFri(fri, log);
                server.stop();
            }
        });
        final FriReport.Opener opener = dryFri((long) (friOpenS * 1000.0),
                (long) (friReadyS * 1000.0), friFail);
        Thread friOpener = new Thread("pegimp-fri-open") {
            @Override
            public void run() {
                fri.open(opener, log);
            }
        };
        friOpener.setDaemon(true);
        friOpener.start();
        try {
            server.serve();
        } finally {
            closeFri(fri, log);
        }
    }

    /** Closes the FRI session exactly once (when serve() ends and from the shutdown hook). */
    private static void closeFri(FriReport fri, TrialServer.Log log) {
        if (fri.close()) {
            log.info("FRI session closed");
        }
    }
}
