package pegimp.sunrise;

import static com.kuka.roboticsAPI.motionModel.BasicMotions.linRel;
import static com.kuka.roboticsAPI.motionModel.BasicMotions.positionHold;
import static com.kuka.roboticsAPI.motionModel.BasicMotions.ptp;

import java.io.Serializable;
import java.lang.reflect.InvocationTargetException;
import java.util.Collections;
import java.util.IdentityHashMap;
import java.util.List;
import java.util.Map;
import java.util.concurrent.CountDownLatch;
import java.util.concurrent.LinkedBlockingQueue;
import java.util.concurrent.TimeUnit;

import javax.inject.Inject;
import javax.inject.Named;

import com.kuka.common.ThreadUtil;
import com.kuka.roboticsAPI.applicationModel.RoboticsAPIApplication;
import com.kuka.roboticsAPI.conditionModel.ForceCondition;
import com.kuka.roboticsAPI.deviceModel.Device;
import com.kuka.roboticsAPI.deviceModel.JointPosition;
import com.kuka.roboticsAPI.deviceModel.LBR;
import com.kuka.roboticsAPI.geometricModel.CartDOF;
import com.kuka.roboticsAPI.geometricModel.Frame;
import com.kuka.roboticsAPI.geometricModel.ObjectFrame;
import com.kuka.roboticsAPI.geometricModel.Tool;
import com.kuka.roboticsAPI.geometricModel.World;
import com.kuka.roboticsAPI.geometricModel.math.CoordinateAxis;
import com.kuka.roboticsAPI.geometricModel.math.Matrix;
import com.kuka.roboticsAPI.geometricModel.math.Rotation;
import com.kuka.roboticsAPI.geometricModel.math.Transformation;
import com.kuka.roboticsAPI.geometricModel.math.Vector;
import com.kuka.roboticsAPI.motionModel.ErrorHandlingAction;
import com.kuka.roboticsAPI.motionModel.IErrorHandler;
import com.kuka.roboticsAPI.motionModel.IMotion;
import com.kuka.roboticsAPI.motionModel.IMotionContainer;
import com.kuka.roboticsAPI.motionModel.controlModeModel.CartesianImpedanceControlMode;
import com.kuka.roboticsAPI.motionModel.controlModeModel.CartesianSineImpedanceControlMode;
import com.kuka.roboticsAPI.motionModel.controlModeModel.JointImpedanceControlMode;
import com.kuka.roboticsAPI.persistenceModel.processDataModel.IProcessData;
import com.kuka.roboticsAPI.sensorModel.ForceSensorData;
import com.kuka.roboticsAPI.uiModel.ApplicationDialogType;
import com.kuka.task.ITaskLogger;

/**
 * Robot application: serves the pegimp command channel and runs each requested trial with the
 * authors' Algorithm 1 ({@link TrialSequence}). Targets the Sunrise.OS 1.x API layout
 * ({@code com.kuka.roboticsAPI...}).
 *
 * <p>The command channel runs in its own threads; every motion is commanded from the
 * application's main thread ({@link #run()} takes the accepted trials from a queue), so the
 * smartPAD's start/stop and the application's lifecycle apply to the motions as to any
 * application. Network settings and the shared secret come from the application's process data
 * ({@code pegimp_bind_address}, {@code pegimp_port}, {@code pegimp_secret}; sunrise/README.md).
 *
 * <p>Differences to the authors' app: parameters come over the network and are range-checked
 * here again; the insertion's sine mode gets the trial's rotational damping unless
 * {@link #REPRODUCE_ORIGINAL_ROT_DAMPING} is true; the fired break condition is reported;
 * external force/torque is streamed at 200 Hz while each motion runs asynchronously; a motion
 * error, abort, timeout or robot limit ({@link RobotLimits}) ends the trial ABORTED; the lift
 * moves back up only by what the trial moved down.
 */
public class PegimpTrialApp extends RoboticsAPIApplication implements TrialExecutor {

    /** Process data keys (RoboticsAPI.data.xml of the Sunrise project). */
    static final String KEY_BIND_ADDRESS = "pegimp_bind_address";
    static final String KEY_PORT = "pegimp_port";
    static final String KEY_SECRET = "pegimp_secret";
    /** Boolean; true: a motion error does not halt the trials (default false: it halts). */
    static final String KEY_CONTINUE_AFTER_MOTION_ERROR = "pegimp_continue_after_motion_error";
    /** The tool frame that is moved and in which force, limits and depth are measured. */
    static final String TCP_FRAME = "/TCP";
    /** Class of the FRI part; a project without the FRI option leaves its file out. */
    static final String FRI_SESSION_CLASS = "pegimp.sunrise.FriMonitoringSession";
    /** No complete, valid line from the PC for this long aborts the trial and drops it, ms. */
    public static final long CLIENT_TIMEOUT_MS = 5000;
    /** Wrench sampling rate of the sampler thread, Hz (protocol: at least 100 Hz). */
    public static final double SAMPLE_RATE_HZ = 200.0;
    /** True reproduces the authors' bug: the insertion runs with default ROT damping. */
    public static final boolean REPRODUCE_ORIGINAL_ROT_DAMPING = false;

    static final double VEL_FAST = 0.45;
    static final double VEL_SLOW = 0.1;
    static final double VEL_VERY_SLOW = 0.03;
    static final double SINE_AMPLITUDE = 0.6;
    static final double SINE_FREQUENCY_HZ = 4.5;
    static final double HOLD_JOINT_STIFFNESS = 400.0;
    static final double NULL_SPACE_DAMPING = 0.7;
    static final String TARGET_FRAME = "/p_ori_fin_des";

    @Inject
    private LBR lbr;

    @Inject
    @Named("Adapter")
    private Tool adapter;

    @Inject
    private ITaskLogger logger;

    private ObjectFrame tcp;
    private CartesianImpedanceControlMode liftMode;
    private JointImpedanceControlMode holdMode;
    private ForceCondition contactForce;
    private ForceCondition insertForce;
    private volatile TrialServer server;
    private volatile FriReport fri;
    private volatile boolean disposing;
    /** Trials accepted by the server, run one by one by the main thread. */
    private final LinkedBlockingQueue<Job> jobs = new LinkedBlockingQueue<Job>();
    /** Motion containers the controller reported as failed (message by container). */
    private final Map<IMotionContainer, String> failures =
            Collections.synchronizedMap(new IdentityHashMap<IMotionContainer, String>());

    @Override
    public void initialize() {
        super.initialize();
        RobotLimits.check();
        // Frames first: a missing one refuses the start here, not in the middle of a trial.
        if (getApplicationData().tryGetFrame(TARGET_FRAME) == null) {
            throw new IllegalStateException("frame " + TARGET_FRAME + " missing in the "
                    + "application data: teach it above the hole (sunrise/README.md)");
        }
        tcp = toolFrame(TCP_FRAME);
        adapter.attachTo(lbr.getFlange());
        liftMode = new CartesianImpedanceControlMode();
        liftMode.parametrize(CartDOF.X).setStiffness(350.0);
        liftMode.parametrize(CartDOF.Y).setStiffness(350.0);
        liftMode.parametrize(CartDOF.Z).setStiffness(500.0);
        liftMode.parametrize(CartDOF.A).setStiffness(20.0);
        liftMode.parametrize(CartDOF.B).setStiffness(35.0);
        liftMode.parametrize(CartDOF.C).setStiffness(35.0);
        liftMode.parametrize(CartDOF.TRANSL).setDamping(0.7);
        liftMode.parametrize(CartDOF.ROT).setDamping(0.7);
        liftMode.setNullSpaceDamping(NULL_SPACE_DAMPING);
        holdMode = new JointImpedanceControlMode(HOLD_JOINT_STIFFNESS, HOLD_JOINT_STIFFNESS,
                HOLD_JOINT_STIFFNESS, HOLD_JOINT_STIFFNESS, HOLD_JOINT_STIFFNESS,
                HOLD_JOINT_STIFFNESS, HOLD_JOINT_STIFFNESS);
        // The motions move /TCP itself, so the breaks, limits and depth use the moved frame.
        contactForce = ForceCondition.createSpatialForceCondition(tcp,
                TrialSequence.CONTACT_FORCE_N);
        insertForce = ForceCondition.createNormalForceCondition(tcp, CoordinateAxis.Z,
                TrialSequence.INSERT_FORCE_N);
        // The container reports its own failure (SunriseMotion asks it first); the handler
        // records the containers cancelled with it. Ignore lets the application go on to
        // report the error and then halt the trials (TrialServer) until an operator resumes
        // them on the smartPAD: the controller's acknowledgement never starts a trial.
        getApplicationControl().registerMoveAsyncErrorHandler(new IErrorHandler() {
            @Override
            public ErrorHandlingAction handleError(Device device, IMotionContainer failed,
                                                   List<IMotionContainer> canceled) {
                String message = String.valueOf(failed.getErrorMessage());
                failures.put(failed, message);
                for (IMotionContainer other : canceled) {
                    failures.put(other, "cancelled after a failed motion: " + message);
                }
                logger.warn("motion failed: " + message);
                return ErrorHandlingAction.Ignore;
            }
        });
    }

    /** The tool's frame {@code path}; a missing one refuses the start with one line. */
    private ObjectFrame toolFrame(String path) {
        ObjectFrame frame;
        try {
            frame = adapter.getFrame(path);
        } catch (RuntimeException e) {
            frame = null;
        }
        if (frame == null) {
            throw new IllegalStateException("frame " + path + " missing on the tool 'Adapter' "
                    + "(station configuration, sunrise/README.md)");
        }
        return frame;
    }

    @Override
    public void run() {
        TrialServer.Config config = new TrialServer.Config();
        String bind = processData(KEY_BIND_ADDRESS);
        Integer port = processData(KEY_PORT);
        config.bindAddress = bind;
        config.port = port.intValue();
        config.secret = processData(KEY_SECRET);
        config.clientTimeoutMs = CLIENT_TIMEOUT_MS;
        Boolean continueAfterError = optionalProcessData(KEY_CONTINUE_AFTER_MOTION_ERROR);
        config.haltOnMotionError = continueAfterError == null || !continueAfterError.booleanValue();
        TrialServer.Log log = new TrialServer.Log() {
            @Override
            public void info(String message) {
                logger.info(message);
            }

            @Override
            public void warn(String message) {
                logger.warn(message);
            }
        };
        // Optional FRI monitoring (process data pegimp_fri_*; an empty client IP = off). A bad
        // value stops the application here, before anything opens.
        FriSettings friSettings = FriSettings.of(
                this.<String>optionalProcessData(FriSettings.KEY_CLIENT_IP),
                this.<Integer>optionalProcessData(FriSettings.KEY_SEND_PERIOD_MS),
                this.<Integer>optionalProcessData(FriSettings.KEY_PORT_ON_REMOTE),
                this.<Integer>optionalProcessData(FriSettings.KEY_PORT_ON_CONTROLLER));
        FriReport report = new FriReport(friSettings);
        fri = report;
        config.fri = report;
        try {
            serveTrials(config, log, report);
        } finally {
            closeFri();
        }
    }

    private void serveTrials(TrialServer.Config config, final TrialServer.Log log,
                             final FriReport report) {
        final TrialServer current = new TrialServer(config, this, log);
        server = current;
        final Throwable[] failed = {null};
        Thread channel = new Thread("pegimp-command-channel") {
            @Override
            public void run() {
                try {
                    current.serve();
                } catch (Throwable e) {
                    failed[0] = e;
                }
            }
        };
        channel.setDaemon(true);
        channel.start();
        // FRI opens beside the channel: HELLO is answered ("opening") and trials run while the
        // session waits for the PC; a failure is reported as state "error", trials go on.
        Thread friOpener = new Thread("pegimp-fri-open") {
            @Override
            public void run() {
                report.open(new FriReport.Opener() {
                    @Override
                    public FriReport.Session open(FriSettings settings) throws Exception {
                        return openFri(settings, log);
                    }
                }, log);
            }
        };
        friOpener.setDaemon(true);
        friOpener.start();
        // The main thread commands every motion.
        while (!disposing && channel.isAlive()) {
            Job job;
            try {
                job = jobs.poll(100, TimeUnit.MILLISECONDS);
            } catch (InterruptedException e) {
                break;
            }
            if (job != null) {
                job.runHere();
            }
            String halted = current.haltedReason();
            if (halted != null && !disposing) {
                askOperatorToResume(current, halted);
            }
        }
        current.stop();
        if (failed[0] != null) {
            logger.error("command channel failed: " + failed[0]);
        }
    }

    /**
     * Halted after a motion error: a modal dialog on the smartPAD, answered by a person, resumes
     * the trials (a dialog rather than a process-data flag, which could be left set and would
     * then let every later error pass unseen). Blocks the main thread, which has no trial to
     * run meanwhile (every RUN is refused "halted").
     */
    private void askOperatorToResume(TrialServer current, String reason) {
        logger.warn("pegimp halted: " + reason + "; waiting for the operator on the smartPAD");
        getApplicationUI().displayModalDialog(ApplicationDialogType.WARNING,
                "pegimp trials halted after a motion error:\n" + reason
                + "\nInspect the cell and the arm, then resume.", "Resume trials");
        if (!disposing) {
            current.resume();
        }
    }

    /**
     * Opens the FRI monitoring session through {@link #FRI_SESSION_CLASS}, loaded by name so that
     * a project without the Fast Robot Interface option builds without that file; a missing
     * class is reported as FRI state "error".
     */
    private FriReport.Session openFri(FriSettings settings, TrialServer.Log log)
            throws Exception {
        Class<?> type;
        try {
            type = Class.forName(FRI_SESSION_CLASS);
        } catch (ClassNotFoundException e) {
            throw new IllegalStateException("FRI monitoring is not built into this application "
                    + "(FriMonitoringSession.java left out: the project has no Fast Robot "
                    + "Interface option)", e);
        }
        try {
            return (FriReport.Session) type.getDeclaredMethod("open", LBR.class,
                    FriSettings.class, TrialServer.Log.class).invoke(null, lbr, settings, log);
        } catch (InvocationTargetException e) {
            Throwable cause = e.getCause();
            if (cause instanceof Exception) {
                throw (Exception) cause;
            }
            throw e;
        }
    }

    /** A process data value; a missing key stops the application with a clear message. */
    private <T extends Serializable> T processData(String key) {
        T value = optionalProcessData(key);
        if (value == null) {
            throw new IllegalStateException("process data '" + key + "' missing or empty: "
                    + "define it in the project's RoboticsAPI.data.xml (sunrise/README.md)");
        }
        return value;
    }

    /** A process data value, or null when the key is not defined or has no value. */
    private <T extends Serializable> T optionalProcessData(String key) {
        IProcessData entry = getApplicationData().tryGetProcessData(key);
        if (entry == null) {
            return null;
        }
        T value = entry.getValue();
        return value;
    }

    /** Closes the FRI session exactly once: called when run() ends and from dispose(). */
    private void closeFri() {
        FriReport report = fri;
        if (report != null && report.close()) {
            logger.info("FRI session closed");
        }
    }

    @Override
    public void dispose() {
        disposing = true;
        closeFri();
        TrialServer current = server;
        if (current != null) {
            current.stop();
        }
        super.dispose();
    }

    @Override
    public String rotDampingMode() {
        return REPRODUCE_ORIGINAL_ROT_DAMPING ? "original" : "fixed";
    }

    /** Called by the server's trial thread: hand the trial to the main thread and wait. */
    @Override
    public Outcome execute(Protocol.TrialSpec spec, SampleSink sink, AbortFlag abort)
            throws Exception {
        Job job = new Job(spec, sink, abort);
        jobs.put(job);
        while (!job.done.await(100, TimeUnit.MILLISECONDS)) {
            if (disposing && jobs.remove(job)) {
                return new Outcome("aborted", Double.NaN, Double.NaN, 0.0, "abort",
                        "application stopping");
            }
        }
        if (job.error != null) {
            throw job.error;
        }
        return job.outcome;
    }

    /** One trial handed from the server's trial thread to the main thread. */
    private final class Job {
        final Protocol.TrialSpec spec;
        final SampleSink sink;
        final AbortFlag abort;
        final CountDownLatch done = new CountDownLatch(1);
        Outcome outcome;
        Exception error;

        Job(Protocol.TrialSpec spec, SampleSink sink, AbortFlag abort) {
            this.spec = spec;
            this.sink = sink;
            this.abort = abort;
        }

        void runHere() {
            try {
                failures.clear();
                outcome = new TrialSequence(new SunriseArm(spec)).run(spec, sink, abort);
            } catch (Exception e) {
                error = e;
            } finally {
                done.countDown();
            }
        }
    }

    /** The LBR as {@link TrialSequence} sees it, with the trial's control modes. */
    private final class SunriseArm implements TrialSequence.Arm {
        private final CartesianImpedanceControlMode alignMode;
        private final CartesianSineImpedanceControlMode sineMode;

        SunriseArm(Protocol.TrialSpec spec) {
            double[] k = spec.parameters;
            alignMode = new CartesianImpedanceControlMode();
            setTrialStiffness(alignMode, k);
            alignMode.parametrize(CartDOF.TRANSL).setDamping(k[6]);
            alignMode.parametrize(CartDOF.ROT).setDamping(k[7]);
            alignMode.setNullSpaceDamping(NULL_SPACE_DAMPING);
            // A fresh sine mode per trial, so "default rotational damping" means Sunrise's.
            sineMode = new CartesianSineImpedanceControlMode();
            setTrialStiffness(sineMode, k);
            sineMode.parametrize(CartDOF.TRANSL).setDamping(k[6]);
            if (!REPRODUCE_ORIGINAL_ROT_DAMPING) {
                sineMode.parametrize(CartDOF.ROT).setDamping(k[7]);  // the fix
            }
            sineMode.parametrize(CartDOF.A).setAmplitude(SINE_AMPLITUDE);
            sineMode.parametrize(CartDOF.A).setFrequency(SINE_FREQUENCY_HZ);
            sineMode.setNullSpaceDamping(NULL_SPACE_DAMPING);
        }

        @Override
        public TrialSequence.Motion start(TrialSequence.Step step, Protocol.TrialSpec spec,
                                          double liftMm) throws Exception {
            IMotion motion;
            switch (step) {
                case PTP:
                    double[] q = TrialSequence.Q0_DEG;
                    // Seven values, as public applications construct it (rad).
                    motion = ptp(new JointPosition(Math.toRadians(q[0]), Math.toRadians(q[1]),
                            Math.toRadians(q[2]), Math.toRadians(q[3]), Math.toRadians(q[4]),
                            Math.toRadians(q[5]), Math.toRadians(q[6])))
                            .setJointVelocityRel(VEL_FAST);
                    break;
                case APPROACH:
                    motion = linRel(0.0, 0.0, -TrialSequence.APPROACH_MM, World.Current.getRootFrame())
                            .setJointVelocityRel(VEL_VERY_SLOW);
                    break;
                case CONTACT:
                    motion = linRel(TrialSequence.SLIDE_MM[0], TrialSequence.SLIDE_MM[1],
                            TrialSequence.SLIDE_MM[2], World.Current.getRootFrame()).setJointVelocityRel(VEL_VERY_SLOW)
                            .breakWhen(contactForce);
                    break;
                case ALIGN:
                    motion = linRel(alignment(), tcp).setJointVelocityRel(VEL_SLOW)
                            .setMode(alignMode);
                    break;
                case INSERT:
                    motion = linRel(0.0, 0.0, -TrialSequence.INSERT_MM, World.Current.getRootFrame())
                            .setJointVelocityRel(VEL_VERY_SLOW).setMode(sineMode)
                            .breakWhen(insertForce);
                    break;
                case HOLD:
                    motion = positionHold(holdMode, TrialSequence.HOLD_MS, TimeUnit.MILLISECONDS);
                    break;
                case LIFT:
                    motion = linRel(0.0, 0.0, Math.min(liftMm, RobotLimits.MAX_LIFT_MM), World.Current.getRootFrame())
                            .setJointVelocityRel(VEL_SLOW).setMode(liftMode);
                    break;
                default:
                    throw new IllegalArgumentException("unknown step " + step);
            }
            // /TCP itself is moved: the motion frame is the frame limits and depth are read in.
            return new SunriseMotion(tcp.moveAsync(motion), failures);
        }

        @Override
        public double[] tcpMm() {
            Frame pose = lbr.getCurrentCartesianPosition(tcp);
            return new double[] {pose.getX(), pose.getY(), pose.getZ()};
        }

        @Override
        public double forceN() {
            Vector force = lbr.getExternalForceTorque(tcp, World.Current.getRootFrame())
                    .getForce();
            double x = force.getX();
            double y = force.getY();
            double z = force.getZ();
            return Math.sqrt(x * x + y * y + z * z);
        }

        @Override
        public double[] alignGoalMm() {
            Vector goal = getApplicationData().getFrame(TARGET_FRAME)
                    .getTransformationFromParent().getTranslation();
            return new double[] {goal.getX(), goal.getY(),
                goal.getZ() - TrialSequence.ALIGN_LOWER_MM};
        }

        @Override
        public TrialSequence.Sampler startSampler(SampleSink sink, long startedNs) {
            Sampler sampler = new Sampler(sink, startedNs);
            sampler.start();
            return sampler;
        }

        @Override
        public void sleep(long ms) {
            ThreadUtil.milliSleep(ms);  // an interrupt: ThreadInterruptedException, flag set
        }

        @Override
        public long elapsedNs(long startedNs) {
            return System.nanoTime() - startedNs;
        }

        @Override
        public long nowNs() {
            return System.nanoTime();
        }
    }

    /** Relative motion from the current /TCP pose to the target frame lowered 6 mm, in /TCP. */
    private Transformation alignment() {
        Transformation current = lbr.getCurrentCartesianPosition(tcp).getTransformationFromParent();
        Transformation target = getApplicationData().getFrame(TARGET_FRAME)
                .getTransformationFromParent();
        Matrix worldToTcp = current.getRotation().getMatrix().transpose();
        Vector goal = target.getTranslation();
        goal = goal.withZ(goal.getZ() - TrialSequence.ALIGN_LOWER_MM);
        Vector delta = worldToTcp.multiply(goal.subtract(current.getTranslation()));
        Rotation turn = Rotation.of(worldToTcp).compose(target.getRotation());
        return Transformation.of(delta, turn);
    }

    /** Samples external force/torque and TCP z every 5 ms until stopped. */
    private final class Sampler extends Thread implements TrialSequence.Sampler {
        private final SampleSink sink;
        private final long started;
        private volatile boolean running = true;

        Sampler(SampleSink sink, long started) {
            super("pegimp-wrench-sampler");
            setDaemon(true);
            this.sink = sink;
            this.started = started;
        }

        @Override
        public void run() {
            long periodNs = (long) (1e9 / SAMPLE_RATE_HZ);
            long next = System.nanoTime();
            boolean warned = false;
            while (running) {
                try {
                    ForceSensorData data = lbr.getExternalForceTorque(tcp,
                            World.Current.getRootFrame());
                    Frame pose = lbr.getCurrentCartesianPosition(tcp);
                    Vector force = data.getForce();
                    Vector torque = data.getTorque();
                    sink.sample((System.nanoTime() - started) / 1e9, force.getX(), force.getY(),
                            force.getZ(), torque.getX(), torque.getY(), torque.getZ(),
                            pose.getZ() / 1000.0);
                } catch (RuntimeException e) {
                    if (!warned) {
                        logger.warn("wrench sampling failed: " + e);
                        warned = true;
                    }
                }
                next += periodNs;
                long sleep = (next - System.nanoTime()) / 1000000L;
                if (sleep > 0) {
                    ThreadUtil.milliSleep(sleep);
                } else {
                    next = System.nanoTime();
                }
            }
        }

        @Override
        public void finish() {
            running = false;
            try {
                join(1000);
            } catch (InterruptedException e) {
                Thread.currentThread().interrupt();
            }
        }
    }

    /** The trial's six stiffnesses (N/m, Nm/rad; A/B/C = rotation about z/y/x) on a mode. */
    private static void setTrialStiffness(CartesianImpedanceControlMode mode, double[] k) {
        mode.parametrize(CartDOF.X).setStiffness(k[0]);
        mode.parametrize(CartDOF.Y).setStiffness(k[1]);
        mode.parametrize(CartDOF.Z).setStiffness(k[2]);
        mode.parametrize(CartDOF.A).setStiffness(k[3]);
        mode.parametrize(CartDOF.B).setStiffness(k[4]);
        mode.parametrize(CartDOF.C).setStiffness(k[5]);
    }
}
