package pegimp.sunrise;

import java.io.Serializable;
import java.lang.reflect.Field;
import java.lang.reflect.InvocationTargetException;
import java.lang.reflect.Method;
import java.util.ArrayList;
import java.util.Collections;
import java.util.HashMap;
import java.util.IdentityHashMap;
import java.util.List;
import java.util.Map;

import com.kuka.roboticsAPI.applicationModel.IApplicationData;
import com.kuka.roboticsAPI.deviceModel.LBR;
import com.kuka.roboticsAPI.executionModel.IFiredConditionInfo;
import com.kuka.roboticsAPI.geometricModel.ObjectFrame;
import com.kuka.roboticsAPI.geometricModel.Tool;
import com.kuka.roboticsAPI.motionModel.IMotionContainer;
import com.kuka.roboticsAPI.persistenceModel.processDataModel.IProcessData;
import com.kuka.task.ITaskLogger;

/**
 * Test doubles of the Sunrise API (written against the stubs' public signatures) that run parts of
 * the robot application in a test JVM. One scenario per run, named by the first argument; each
 * prints what a test asserts on, one fact per line.
 */
public final class ApiHarness {

    private ApiHarness() {
    }

    public static void main(String[] args) throws Exception {
        String scenario = args[0];
        if (scenario.equals("container-error")) {
            containerError();
        } else if (scenario.equals("frames")) {
            frames(args[1]);
        } else if (scenario.equals("fri-missing")) {
            friMissing();
        } else {
            throw new IllegalArgumentException("unknown scenario " + scenario);
        }
    }

    /** A motion container as Sunrise reports it: finishes after some polls, or fails. */
    static final class ScriptedContainer implements IMotionContainer {
        private int polls;
        private final int finishAfter;
        private final String error;
        boolean cancelled;

        ScriptedContainer(int finishAfter, String error) {
            this.finishAfter = finishAfter;
            this.error = error;
        }

        @Override
        public boolean isFinished() {
            polls++;
            // Sunrise marks a failed container failed before it releases isFinished().
            return cancelled || polls > finishAfter || (error != null && polls > 1);
        }

        @Override
        public boolean hasError() {
            return error != null && polls > 0;
        }

        @Override
        public String getErrorMessage() {
            return hasError() ? error : null;
        }

        @Override
        public void cancel() {
            cancelled = true;
        }

        @Override
        public IFiredConditionInfo getFiredBreakConditionInfo() {
            return null;
        }
    }

    /**
     * The ALIGN container fails; the move-async error handler has not run (it runs later on
     * another thread), so the handler's map is empty while the sequence polls.
     */
    private static void containerError() throws Exception {
        final Map<IMotionContainer, String> failures =
                Collections.synchronizedMap(new IdentityHashMap<IMotionContainer, String>());
        final List<String> queued = new ArrayList<String>();
        TrialSequence.Arm arm = new TrialSequence.Arm() {
            private long clock;

            @Override
            public TrialSequence.Motion start(TrialSequence.Step step, Protocol.TrialSpec spec,
                                              double liftMm) {
                queued.add(step.name().toLowerCase());
                String error = step == TrialSequence.Step.ALIGN ? "collision detected" : null;
                return new SunriseMotion(new ScriptedContainer(3, error), failures);
            }

            @Override
            public double[] tcpMm() {
                return new double[] {0.0, 0.0, -150.0};
            }

            @Override
            public double forceN() {
                return 0.0;
            }

            @Override
            public double[] alignGoalMm() {
                return new double[] {0.0, 0.0, -170.0};
            }

            @Override
            public TrialSequence.Sampler startSampler(TrialExecutor.SampleSink sink,
                                                      long startedNs) {
                return new TrialSequence.Sampler() {
                    @Override
                    public void finish() {
                    }
                };
            }

            @Override
            public void sleep(long ms) {
                clock += ms * 1000000L;
            }

            @Override
            public long elapsedNs(long startedNs) {
                return clock - startedNs;
            }

            @Override
            public long nowNs() {
                return clock;
            }
        };
        Protocol.TrialSpec spec = Protocol.parseRun(("RUN 1 1 square 60.0 350.0 350.0 500.0 "
                + "20.0 35.0 35.0 0.7 0.7").split(" "));
        TrialSequence sequence = new TrialSequence(arm);
        TrialExecutor.Outcome outcome = sequence.run(spec, new TrialExecutor.SampleSink() {
            @Override
            public void sample(double tS, double fx, double fy, double fz, double tx, double ty,
                               double tz, double zM) {
            }
        }, new TrialExecutor.AbortFlag());
        System.out.println("outcome " + outcome.outcome);
        System.out.println("break " + outcome.breakCondition);
        System.out.println("detail " + outcome.detail);
        System.out.println("queued " + queued);
        System.out.println("journal " + sequence.journal());
    }

    /** The tool 'Adapter' with the frames given. */
    static final class HarnessTool extends Tool {
        final Map<String, ObjectFrame> frames = new HashMap<String, ObjectFrame>();

        HarnessTool() {
            super("Adapter");
        }

        @Override
        public ObjectFrame getFrame(String path) {
            return frames.get(path);
        }

        @Override
        public ObjectFrame getDefaultMotionFrame() {
            return frames.get("/TCP");
        }

        @Override
        public void attachTo(ObjectFrame parent) {
        }
    }

    static final class HarnessLbr extends LBR {
        @Override
        public ObjectFrame getFlange() {
            return new ObjectFrame();
        }
    }

    /** Application data with the frames and process data given. */
    static final class HarnessData implements IApplicationData {
        final Map<String, ObjectFrame> frames = new HashMap<String, ObjectFrame>();

        @Override
        public ObjectFrame getFrame(String path) {
            ObjectFrame frame = frames.get(path);
            if (frame == null) {
                throw new IllegalArgumentException("no frame " + path);
            }
            return frame;
        }

        @Override
        public ObjectFrame tryGetFrame(String path) {
            return frames.get(path);
        }

        @Override
        public IProcessData getProcessData(String id) {
            throw new IllegalArgumentException("no process data " + id);
        }

        @Override
        public IProcessData tryGetProcessData(String id) {
            return null;
        }
    }

    /** The robot application with test doubles in its injected fields. */
    static final class HarnessApp extends PegimpTrialApp {
        final HarnessData data = new HarnessData();

        @Override
        public IApplicationData getApplicationData() {
            return data;
        }
    }

    private static HarnessApp app(HarnessTool tool) throws Exception {
        HarnessApp app = new HarnessApp();
        inject(app, "lbr", new HarnessLbr());
        inject(app, "adapter", tool);
        inject(app, "logger", new ITaskLogger() {
            @Override
            public void info(String message) {
                System.out.println("log info " + message);
            }

            @Override
            public void warn(String message) {
                System.out.println("log warn " + message);
            }

            @Override
            public void error(String message) {
                System.out.println("log error " + message);
            }
        });
        return app;
    }

    private static void inject(Object app, String name, Object value) throws Exception {
        Field field = PegimpTrialApp.class.getDeclaredField(name);
        field.setAccessible(true);
        field.set(app, value);
    }

    /** initialize() with one frame missing ("target", "tcp") or none ("none"). */
    private static void frames(String missing) throws Exception {
        HarnessTool tool = new HarnessTool();
        if (!missing.equals("tcp")) {
            tool.frames.put("/TCP", new ObjectFrame());
        }
        HarnessApp app = app(tool);
        if (!missing.equals("target")) {
            app.data.frames.put(PegimpTrialApp.TARGET_FRAME, new ObjectFrame());
        }
        try {
            app.initialize();
            System.out.println("initialized");
        } catch (RuntimeException e) {
            System.out.println("refused " + e.getClass().getSimpleName() + ": " + e.getMessage());
        }
    }

    /** Opening FRI in a build without FriMonitoringSession.java. */
    private static void friMissing() throws Exception {
        HarnessApp app = app(new HarnessTool());
        Method open = PegimpTrialApp.class.getDeclaredMethod("openFri", FriSettings.class,
                TrialServer.Log.class);
        open.setAccessible(true);
        FriSettings settings = FriSettings.of("127.0.0.1", Integer.valueOf(5),
                Integer.valueOf(30200), Integer.valueOf(30200));
        try {
            open.invoke(app, settings, null);
            System.out.println("opened");
        } catch (InvocationTargetException e) {
            System.out.println("failed " + e.getCause().getClass().getSimpleName() + ": "
                    + e.getCause().getMessage());
        }
    }

    /** Keeps the Serializable import honest: process data values are Serializable. */
    static Serializable sample() {
        return "x";
    }
}
