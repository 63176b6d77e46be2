package pegimp.sunrise;

import java.util.ArrayList;
import java.util.List;
import java.util.Locale;
import java.util.concurrent.atomic.AtomicInteger;

import com.kuka.common.ThreadInterruptedException;
import com.kuka.common.ThreadUtil;

/**
 * A motion-free executor for checking the robot side on a PC: it runs the real
 * {@link TrialSequence} (same steps, same stop rules, same lift bound) against a simulated arm
 * on a virtual clock, and appends the sequence's journal to each RESULT. It never touches a
 * robot. Faults can be injected at any step: an abort, a motion error, an excessive force, an
 * interrupt of the trial's thread. The arm waits through Sunrise's {@code ThreadUtil.milliSleep}
 * (the stub behaves like the real one), so an interrupt takes the robot's path.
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
    private final TrialSequence.Step interruptAt;
    private final boolean interruptInPause;
    /** Force the {@code --force-at} step reaches, N (default: twice the limit). */
    double injectedForceN = 2.0 * RobotLimits.MAX_FORCE_N;
    /** The TCP drifts 150 mm in +x during this step (out of the workspace box), null: never. */
    TrialSequence.Step driftAt;
    /** How deep the insertion goes, mm. */
    double insertDepthMm = INSERT_DEPTH_MM;
    /** Reading the force fails (an unchecked exception) while the lift runs. */
    boolean liftThrows;
    /** Trials in execute() now, and the most there ever were at once (server side: 1). */
    private final AtomicInteger running = new AtomicInteger();
    private final AtomicInteger maxConcurrent = new AtomicInteger();

    public DryRunExecutor(double durationS, double timeScale, TrialSequence.Step abortAt,
                          TrialSequence.Step failAt, TrialSequence.Step forceAt,
                          String interruptAt) {
        this.durationS = durationS;
        this.timeScale = timeScale;
        this.abortAt = abortAt;
        this.failAt = failAt;
        this.forceAt = forceAt;
        this.interruptInPause = "pause".equals(interruptAt);
        this.interruptAt = interruptInPause ? TrialSequence.Step.CONTACT : step(interruptAt);
    }

    @Override
    public String rotDampingMode() {
        return "fixed";
    }

    @Override
    public Outcome execute(Protocol.TrialSpec spec, SampleSink sink, AbortFlag abort)
            throws Exception {
        int now = running.incrementAndGet();
        int most = maxConcurrent.get();
        while (now > most && !maxConcurrent.compareAndSet(most, now)) {
            most = maxConcurrent.get();
        }
        DryArm arm = new DryArm(abort);
        TrialSequence sequence = new TrialSequence(arm);
        Outcome result;
        try {
            result = sequence.run(spec, sink, abort);
        } finally {
            Thread.interrupted();  // the injected interrupt belongs to this trial only
            running.decrementAndGet();
        }
        String detail = result.detail + (result.detail.length() > 0 ? "; " : "")
                + "motions left running: " + arm.leftRunning() + "; max concurrent trials: "
                + maxConcurrent.get() + "; dry run: " + sequence.journal();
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
        private final List<DryMotion> started = new ArrayList<DryMotion>();

        DryArm(AbortFlag abort) {
            this.abort = abort;
        }

        /** Steps whose motion is still queued (neither finished, failed nor cancelled). */
        String leftRunning() {
            StringBuilder names = new StringBuilder();
            for (DryMotion motion : started) {
                if (!motion.ended()) {
                    names.append(names.length() > 0 ? " " : "").append(motion.step.name()
                            .toLowerCase(Locale.ROOT));
                }
            }
            return names.length() == 0 ? "none" : names.toString();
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
                    to[2] -= insertDepthMm;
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
            started.add(current);
            return current;
        }

        @Override
        public double[] tcpMm() {
            return tcp.clone();
        }

        @Override
        public double forceN() {
            if (liftThrows && current != null && current.step == TrialSequence.Step.LIFT) {
                throw new IllegalStateException("dry run: force sensor failed during the lift");
            }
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
        public void sleep(long ms) {
            long real = timeScale > 0.0 ? (long) (ms * timeScale) : 0;
            if (real > 0) {
                ThreadUtil.milliSleep(real);  // an interrupt: ThreadInterruptedException
            } else {
                ThreadInterruptedException.checkInterrupted();  // the same, without waiting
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
            private boolean drifted;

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
                if (step == driftAt && s >= 0.5) {
                    tcp[0] += 150.0;  // pushed sideways, out of the workspace box (and stays)
                    drifted = true;
                }
                if (drifted) {
                    tcp[0] = Math.max(tcp[0], from[0] + 150.0);
                }
                force = step == forceAt && s >= 0.5 ? injectedForceN : Math.abs(forceZ());
                if (step == failAt && s >= 0.5) {
                    error = "dry run: injected motion error in " + step.name().toLowerCase();
                }
                if (step == interruptAt && s >= (interruptInPause ? 1.0 : 0.5)) {
                    // As if the application were stopped: mid-motion, or (pause) when the
                    // contact slide ends, so the 200 ms contact pause meets it.
                    Thread.currentThread().interrupt();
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

            boolean ended() {
                return cancelled || error != null || clockNs - startNs >= lengthNs;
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
     * {@code --fail-at STEP}, {@code --force-at STEP}, {@code --interrupt-at STEP} (or {@code pause}:
     * the contact pause), {@code --force-n N} (the force of {@code --force-at}),
     * {@code --drift-at STEP} (the TCP leaves the workspace box), {@code --insert-depth-mm D}
     * (20), {@code --lift-throws true} (the force reading fails during the lift); after a motion
     * error the server is halted (as on the robot) until {@code --resume-after-s S} plays the
     * operator's resume S s later ({@code --on-motion-error continue} does not halt;
     * {@code --halted TEXT} starts halted); a simulated FRI session (no UDP) with
     * {@code --fri-client-ip IP} ({@code --fri-send-period-ms N} 5, {@code --fri-port N} 30200,
     * {@code --fri-open-s S} 0, {@code --fri-ready-after-s S} 0.5, {@code --fri-fail TEXT}: opening
     * fails). The secret comes from the environment (PEGIMP_SUNRISE_SECRET_FILE or
     * PEGIMP_SUNRISE_SECRET), never from the command line. SIGTERM closes the FRI session. A bad
     * option, secret or address ends it with one line on stderr and exit status 2.
     */
    public static void main(String[] args) {
        try {
            serve(args);
        } catch (IllegalArgumentException e) {
            fail(e.getMessage());
        } catch (java.io.IOException e) {
            fail(String.valueOf(e.getMessage()));
        }
    }

    private static void fail(String message) {
        System.err.println("pegimp dry run: " + message);
        System.err.flush();
        System.exit(2);
    }

    /** What the command line asks for, beside the server's own settings. */
    private static final class Options {
        double duration = 1.0;
        double scale = 0.0;
        String abortAt;
        String failAt;
        String forceAt;
        String interruptAt;
        double resumeAfterS = -1.0;
        double forceN = 2.0 * RobotLimits.MAX_FORCE_N;
        String driftAt;
        double insertDepthMm = INSERT_DEPTH_MM;
        boolean liftThrows;
        String halted;
        String friIp;
        int friPeriod = 5;
        int friPort = FriSettings.MIN_PORT;
        double friOpenS = 0.0;
        double friReadyS = 0.5;
        String friFail;
    }

    /** Long because it lists every option, one branch each. */
    private static Options parse(String[] args, TrialServer.Config config) {
        Options o = new Options();
        if (args.length % 2 != 0) {
            throw new IllegalArgumentException("option " + args[args.length - 1]
                    + " needs a value");
        }
        for (int i = 0; i + 1 < args.length; i += 2) {
            String key = args[i];
            String value = args[i + 1];
            if (key.equals("--bind")) {
                config.bindAddress = value;
            } else if (key.equals("--port")) {
                config.port = Integer.parseInt(value);
            } else if (key.equals("--duration")) {
                o.duration = Double.parseDouble(value);
            } else if (key.equals("--time-scale")) {
                o.scale = Double.parseDouble(value);
            } else if (key.equals("--client-timeout")) {
                config.clientTimeoutMs = (long) (Double.parseDouble(value) * 1000.0);
            } else if (key.equals("--handshake-timeout")) {
                config.handshakeTimeoutMs = (long) (Double.parseDouble(value) * 1000.0);
            } else if (key.equals("--write-timeout")) {
                config.writeTimeoutMs = (long) (Double.parseDouble(value) * 1000.0);
            } else if (key.equals("--abort-at")) {
                o.abortAt = value;
            } else if (key.equals("--fail-at")) {
                o.failAt = value;
            } else if (key.equals("--force-at")) {
                o.forceAt = value;
            } else if (key.equals("--interrupt-at")) {
                o.interruptAt = value;
            } else if (key.equals("--force-n")) {
                o.forceN = Double.parseDouble(value);
            } else if (key.equals("--drift-at")) {
                o.driftAt = value;
            } else if (key.equals("--insert-depth-mm")) {
                o.insertDepthMm = Double.parseDouble(value);
            } else if (key.equals("--lift-throws")) {
                o.liftThrows = Boolean.parseBoolean(value);
            } else if (key.equals("--resume-after-s")) {
                o.resumeAfterS = Double.parseDouble(value);
            } else if (key.equals("--on-motion-error")) {
                if (!value.equals("halt") && !value.equals("continue")) {
                    throw new IllegalArgumentException("--on-motion-error is halt or continue");
                }
                config.haltOnMotionError = value.equals("halt");
            } else if (key.equals("--halted")) {
                o.halted = value;
            } else if (key.equals("--fri-client-ip")) {
                o.friIp = value;
            } else if (key.equals("--fri-send-period-ms")) {
                o.friPeriod = Integer.parseInt(value);
            } else if (key.equals("--fri-port")) {
                o.friPort = Integer.parseInt(value);
            } else if (key.equals("--fri-open-s")) {
                o.friOpenS = Double.parseDouble(value);
            } else if (key.equals("--fri-ready-after-s")) {
                o.friReadyS = Double.parseDouble(value);
            } else if (key.equals("--fri-fail")) {
                o.friFail = value;
            } else {
                throw new IllegalArgumentException("unknown option " + key);
            }
        }
        return o;
    }

    private static void serve(String[] args) throws java.io.IOException {
        RobotLimits.check();
        TrialServer.Config config = new TrialServer.Config();
        config.appName = "PegimpDryRun";
        Options o = parse(args, config);
        try {
            config.secret = Protocol.secretFromEnvironment();
        } catch (java.io.IOException e) {
            throw new IllegalArgumentException("cannot read the secret file named by "
                    + "PEGIMP_SUNRISE_SECRET_FILE: " + e.getMessage(), e);
        }
        final FriReport fri = new FriReport(FriSettings.of(o.friIp, o.friPeriod, o.friPort,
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
        DryRunExecutor executor = new DryRunExecutor(o.duration, o.scale, step(o.abortAt),
                step(o.failAt), step(o.forceAt), o.interruptAt);
        executor.injectedForceN = o.forceN;
        executor.driftAt = step(o.driftAt);
        executor.insertDepthMm = o.insertDepthMm;
        executor.liftThrows = o.liftThrows;
        final TrialServer server = new TrialServer(config, executor, log);
        if (o.halted != null) {
            server.halt(o.halted);
        }
        if (o.resumeAfterS >= 0.0) {
            startOperator(server, (long) (o.resumeAfterS * 1000.0), log);
        }
        Runtime.getRuntime().addShutdownHook(new Thread("pegimp-dry-run-stop") {
            @Override
            public void run() {
                closeFri(fri, log);
                server.stop();
            }
        });
        final FriReport.Opener opener = dryFri((long) (o.friOpenS * 1000.0),
                (long) (o.friReadyS * 1000.0), o.friFail);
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

    /** Plays the operator: {@code afterMs} after each halt, resume on the "smartPAD". */
    private static void startOperator(final TrialServer server, final long afterMs,
                                      final TrialServer.Log log) {
        Thread operator = new Thread("pegimp-dry-run-operator") {
            @Override
            public void run() {
                try {
                    while (true) {
                        Thread.sleep(10);
                        if (server.haltedReason() != null) {
                            Thread.sleep(afterMs);
                            log.info("dry run: the operator resumes on the smartPAD");
                            server.resume();
                        }
                    }
                } catch (InterruptedException e) {
                    Thread.currentThread().interrupt();
                }
            }
        };
        operator.setDaemon(true);
        operator.start();
    }

    /** Closes the FRI session exactly once (when serve() ends and from the shutdown hook). */
    private static void closeFri(FriReport fri, TrialServer.Log log) {
        if (fri.close()) {
            log.info("FRI session closed");
        }
    }
}
