package pegimp.sunrise;

/**
 * The steps of one trial, in order, for the robot application and the dry run alike (the
 * authors' Algorithm 1, kuka_sunrise.md section 1): ptp to q0, approach, contact slide, align,
 * insert, hold, final z, lift. Plain Java: the {@link Arm} does the moving.
 *
 * <p>Every motion is started asynchronously and polled every {@link #POLL_MS} ms; the poll
 * cancels it on abort, timeout, a robot limit ({@link RobotLimits}) or a motion error reported
 * by the controller, and the trial ends ABORTED with the reason. The sampler stops on every
 * path. The lift moves the TCP back up by what the trial moved down since the start pose
 * (never more than {@link RobotLimits#MAX_LIFT_MM}, nothing if the start pose was not reached,
 * none after a motion error reported by the controller: then the arm holds where it stopped).
 */
public final class TrialSequence {

    /** The motions of a trial, in the order they run. */
    public enum Step { PTP, APPROACH, CONTACT, ALIGN, INSERT, HOLD, LIFT }

    // Algorithm 1, lengths in mm as Sunrise uses them.
    static final double[] Q0_DEG = {-42.91, 84.58, 1.0, -71.79, 80.35, 35.83, -11.6};
    static final double APPROACH_MM = 20.0;
    static final double[] SLIDE_MM = {-15.0, -20.0, -2.0};
    static final double CONTACT_FORCE_N = 10.0;
    static final double INSERT_FORCE_N = 55.0;
    static final double ALIGN_LOWER_MM = 6.0;
    static final double INSERT_MM = 90.0;
    static final long CONTACT_PAUSE_MS = 200;
    static final long HOLD_MS = 300;
    /** Success and partial thresholds on the final TCP z in the world frame, mm (calibrate!). */
    static final double SUCCESS_Z_MM = -200.0;
    static final double PARTIAL_Z_MM = -180.0;
    static final long POLL_MS = 5;
    /** Lifts shorter than this are skipped, mm. */
    static final double MIN_LIFT_MM = 0.5;

    /** One started motion, as the controller reports it. */
    public interface Motion {
        boolean isFinished();

        /** The controller's error message if the motion failed, else null. */
        String error();

        /** Stop the motion (the arm holds its position in the active control mode). */
        void cancel();

        /** Description of the break condition that ended the motion, null if none fired. */
        String firedBreak();
    }

    /** Something that streams wrench samples until stopped. */
    public interface Sampler {
        /** Stop streaming and wait (bounded) until the last sample is out. */
        void finish();
    }

    /** What the sequence needs from an arm (the Sunrise robot or the dry run). */
    public interface Arm {
        /** Start {@code step} asynchronously; {@code liftMm} is the lift height (LIFT only). */
        Motion start(Step step, Protocol.TrialSpec spec, double liftMm) throws Exception;

        /** TCP position x, y, z in the world root frame, mm. */
        double[] tcpMm();

        /** Resultant external force at the TCP, N (NaN if unavailable). */
        double forceN();

        /** Position of the alignment goal (target frame lowered), world root frame, mm. */
        double[] alignGoalMm() throws Exception;

        Sampler startSampler(TrialExecutor.SampleSink sink, long startedNs);

        /**
         * Wait {@code ms} (a pause of the sequence or one poll period). An interrupt ends it with
         * an unchecked exception and the thread's interrupt flag set (Sunrise's
         * {@code ThreadUtil.milliSleep} throws {@code ThreadInterruptedException}).
         */
        void sleep(long ms);

        /** Trial time in ns since {@code startedNs} (the arm's clock; the dry run's is virtual). */
        long elapsedNs(long startedNs);

        long nowNs();
    }

    /** Ends the motion steps early: abort, timeout, limit or motion error. */
    static final class Stopped extends Exception {
        private static final long serialVersionUID = 1L;
        final String why;

        Stopped(String why, String detail) {
            super(detail);
            this.why = why;
        }
    }

    private final Arm arm;
    /** Report of the last run: step names as they started, "!" marks the step that stopped. */
    private final StringBuilder journal = new StringBuilder();

    public TrialSequence(Arm arm) {
        this.arm = arm;
    }

    /** Steps of the last run, e.g. {@code ptp approach contact! lift=22.0}. */
    public String journal() {
        return journal.toString().trim();
    }

    /** Run one trial; never leaves the sampler running or the arm below its start height. */
    public TrialExecutor.Outcome run(Protocol.TrialSpec spec, TrialExecutor.SampleSink sink,
                                     TrialExecutor.AbortFlag abort) throws Exception {
        for (int i = 0; i < 8; i++) {
            Protocol.checkParameter(i, spec.parameters[i], spec.requestId);  // the robot's own
        }
        journal.setLength(0);
        long started = arm.nowNs();
        long deadline = started + (long) (Math.min(spec.timeoutS,
                RobotLimits.MAX_TRIAL_TIMEOUT_S) * 1e9);
        Sampler sampler = arm.startSampler(sink, started);
        double[] start = null;
        double zContact = Double.NaN;
        double zFinal = Double.NaN;
        String fired = "none";
        String firedText = "";
        Stopped stop = null;
        String liftProblem = null;
        try {
            try {
                run(Step.PTP, spec, abort, deadline, null, 0.0);
                start = arm.tcpMm();
                run(Step.APPROACH, spec, abort, deadline, start, 0.0);
                Motion slide = run(Step.CONTACT, spec, abort, deadline, start, 0.0);
                String contact = slide.firedBreak() == null ? "no contact on the slide"
                        : "contact at " + CONTACT_FORCE_N + " N";
                pause(CONTACT_PAUSE_MS, "the contact pause");
                double[] goal = arm.alignGoalMm();
                String outside = outsideBox(goal, start);
                if (outside != null) {
                    throw new Stopped("limit_workspace", "alignment goal " + outside);
                }
                run(Step.ALIGN, spec, abort, deadline, start, 0.0);
                zContact = arm.tcpMm()[2];
                Motion insert = run(Step.INSERT, spec, abort, deadline, start, 0.0);
                String info = insert.firedBreak();
                fired = info == null ? "none" : "insert_force_55N";
                firedText = contact + "; insertion ended by "
                        + (info == null ? "end of path" : info);
                run(Step.HOLD, spec, abort, deadline, start, 0.0);
                zFinal = arm.tcpMm()[2];
            } catch (Stopped s) {
                stop = s;
            } finally {
                if (stop != null && stop.why.equals("motion_error")) {
                    // The controller reported a fault: the arm holds, the operator inspects.
                    journal.append(" lift=skipped");
                } else {
                    liftProblem = lift(spec, start);
                }
            }
        } finally {
            sampler.finish();
            journal.append(" sampler_stopped");
        }
        double duration = arm.elapsedNs(started) / 1e9;
        if (stop != null) {
            return new TrialExecutor.Outcome("aborted", Double.NaN, Double.NaN, duration,
                    stop.why, "stopped: " + stop.getMessage()
                    + (liftProblem == null ? "" : "; " + liftProblem));
        }
        if (liftProblem != null) {
            return new TrialExecutor.Outcome("aborted", Double.NaN, zFinal / 1000.0, duration,
                    "lift", liftProblem);
        }
        String outcome = zFinal < SUCCESS_Z_MM ? "success"
                : zFinal < PARTIAL_Z_MM ? "partial" : "failure";
        return new TrialExecutor.Outcome(outcome, (zContact - zFinal) / 1000.0, zFinal / 1000.0,
                duration, fired, firedText);
    }

    /** Move back up by what the trial moved down (bounded); returns a problem or null. */
    private String lift(Protocol.TrialSpec spec, double[] start) {
        if (start == null) {
            journal.append(" lift=0");
            return null;  // the start pose was never reached: nothing was moved down
        }
        if (Thread.currentThread().isInterrupted()) {
            // The application is being stopped: nothing new is queued, the arm holds.
            journal.append(" lift=skipped");
            return "lift skipped: the application thread was interrupted";
        }
        double down = start[2] - arm.tcpMm()[2];
        double liftMm = Math.max(0.0, Math.min(down, RobotLimits.MAX_LIFT_MM));
        if (liftMm < MIN_LIFT_MM) {
            journal.append(" lift=0");
            return null;
        }
        long deadline = arm.nowNs() + (long) (RobotLimits.LIFT_TIMEOUT_S * 1e9);
        try {
            // Not cancelled by the abort that may have caused it: the lift is the retreat.
            run(Step.LIFT, spec, null, deadline, start, liftMm);
            return null;
        } catch (Stopped s) {
            return "lift stopped: " + s.getMessage();
        } catch (Exception e) {
            return "lift failed: " + e;
        }
    }

    /** Start {@code step} and poll it until it ends; cancel and throw on any stop reason. */
    private Motion run(Step step, Protocol.TrialSpec spec, TrialExecutor.AbortFlag abort,
                       long deadline, double[] start, double liftMm) throws Stopped {
        journal.append(' ').append(step.name().toLowerCase());
        if (step == Step.LIFT) {
            journal.append('=').append(Math.round(liftMm * 10.0) / 10.0);
        }
        if (Thread.currentThread().isInterrupted()) {
            journal.append('!');
            throw new Stopped("abort", "interrupted before " + step.name().toLowerCase());
        }
        Motion motion;
        try {
            motion = arm.start(step, spec, liftMm);
        } catch (Exception e) {
            journal.append('!');
            throw new Stopped("motion_error", step.name().toLowerCase() + " could not start: "
                    + e);
        }
        try {
            return poll(motion, step, abort, deadline, start);
        } catch (Stopped s) {
            throw s;  // poll cancelled the motion
        } catch (RuntimeException e) {
            // Any exception while the motion is queued cancels it (also the unchecked interrupt
            // of Sunrise's sleep, which leaves the thread's interrupt flag set).
            motion.cancel();
            journal.append('!');
            if (Thread.currentThread().isInterrupted()) {
                throw new Stopped("abort", "interrupted during " + step.name().toLowerCase());
            }
            throw e;
        }
    }

    /** Poll a started motion until it ends; cancel it and throw on any stop reason. */
    private Motion poll(Motion motion, Step step, TrialExecutor.AbortFlag abort, long deadline,
                        double[] start) throws Stopped {
        while (true) {
            String why = null;
            String detail = null;
            String error = motion.error();
            if (error != null) {
                why = "motion_error";
                detail = step.name().toLowerCase() + " failed: " + error;
            } else if (motion.isFinished()) {
                return motion;
            } else if (abort != null && abort.isRaised()) {
                why = "abort";
                detail = "abort during " + step.name().toLowerCase();
            } else if (arm.nowNs() > deadline) {
                why = "timeout";
                detail = "time limit reached during " + step.name().toLowerCase();
            } else {
                double force = arm.forceN();
                String outside = start == null ? null : outsideBox(arm.tcpMm(), start);
                if (force > RobotLimits.MAX_FORCE_N) {
                    why = "limit_force";
                    detail = "external force " + force + " N above " + RobotLimits.MAX_FORCE_N
                            + " N during " + step.name().toLowerCase();
                } else if (outside != null) {
                    why = "limit_workspace";
                    detail = "TCP " + outside + " during " + step.name().toLowerCase();
                }
            }
            if (why != null) {
                motion.cancel();
                journal.append('!');
                throw new Stopped(why, detail);
            }
            arm.sleep(POLL_MS);
        }
    }

    /** A pause between motions; an interrupt ends the trial as an abort. */
    private void pause(long ms, String what) throws Stopped {
        try {
            arm.sleep(ms);
        } catch (RuntimeException e) {
            if (Thread.currentThread().isInterrupted()) {
                journal.append('!');
                throw new Stopped("abort", "interrupted during " + what);
            }
            throw e;
        }
    }

    /** Null if {@code p} lies in the workspace box around {@code start}, else a description. */
    static String outsideBox(double[] p, double[] start) {
        double dx = p[0] - start[0];
        double dy = p[1] - start[1];
        double dz = p[2] - start[2];
        if (Math.abs(dx) > RobotLimits.WORKSPACE_XY_MM || Math.abs(dy) > RobotLimits.WORKSPACE_XY_MM
                || dz < -RobotLimits.WORKSPACE_DOWN_MM || dz > RobotLimits.WORKSPACE_UP_MM) {
            return "outside the workspace box (" + dx + ", " + dy + ", " + dz
                    + " mm from the start pose)";
        }
        return null;
    }
}
