package pegimp.sunrise;

import java.util.regex.Pattern;

/**
 * Protocol version 4 of the pegimp command channel (docs/sunrise_protocol.md): constants,
 * number grammar, range checks and line formatting. Plain Java, no Sunrise API.
 */
public final class Protocol {

    /**
     * 2: HELLO carries the shared secret; 3: WELCOME and STATUS report the FRI session; 4: they
     * report the robot state ({@code ready}, {@code halted}) and RUN may be refused
     * {@code halted}.
     */
    public static final int VERSION = 4;
    public static final String CLIENT_APP = "pegimp";
    /** Maximum line length in bytes, including the terminating newline. */
    public static final int MAX_LINE_BYTES = 1024;
    public static final long MAX_REQUEST_ID = 2147483647L;
    public static final double MAX_TRIAL_TIMEOUT_S = RobotLimits.MAX_TRIAL_TIMEOUT_S;

    // Renderable limits; must equal RENDERABLE_LIMITS in pegimp_ros/core/impedance.py
    // (test/test_sunrise_java.py compares them).
    public static final double TRANSLATIONAL_STIFFNESS_MIN = 50.0;
    public static final double TRANSLATIONAL_STIFFNESS_MAX = 1000.0;
    public static final double ROTATIONAL_STIFFNESS_MIN = 5.0;
    public static final double ROTATIONAL_STIFFNESS_MAX = 200.0;
    public static final double DAMPING_RATIO_MIN = 0.1;
    public static final double DAMPING_RATIO_MAX = 0.9;

    public static final String[] PARAMETER_NAMES = {
        "k_x", "k_y", "k_z", "k_a", "k_b", "k_c", "zeta_t", "zeta_r"};
    public static final String[] PEGS = {"triangle", "square", "hexagon", "cylinder"};

    private static final Pattern NUMBER =
            Pattern.compile("[-+]?[0-9]+(\\.[0-9]+)?([eE][-+]?[0-9]+)?");
    private static final Pattern ID = Pattern.compile("0|[1-9][0-9]{0,18}");
    private static final Pattern SECRET = Pattern.compile("[A-Za-z0-9_.:=/+-]{16,64}");
    private static final Pattern NON_TOKEN = Pattern.compile("[^A-Za-z0-9_.:=/+-]");

    private Protocol() {
    }

    /** A line that does not follow the grammar; {@code requestId} is 0 when unknown. */
    public static class BadLineException extends Exception {
        private static final long serialVersionUID = 1L;
        public final long requestId;
        public final String code;

        public BadLineException(String code, long requestId, String message) {
            super(message);
            this.code = code;
            this.requestId = requestId;
        }
    }

    /** One validated trial request. */
    public static final class TrialSpec {
        public final long requestId;
        public final long trialId;
        public final String peg;
        public final double timeoutS;
        /** k_x k_y k_z (N/m), k_a k_b k_c (Nm/rad), zeta_t zeta_r. */
        public final double[] parameters;

        TrialSpec(long requestId, long trialId, String peg, double timeoutS, double[] parameters) {
            this.requestId = requestId;
            this.trialId = trialId;
            this.peg = peg;
            this.timeoutS = timeoutS;
            this.parameters = parameters;
        }
    }

    public static double parseNumber(String token, String name, long requestId)
            throws BadLineException {
        if (!NUMBER.matcher(token).matches()) {
            throw new BadLineException("bad_request", requestId,
                    name + ": '" + clip(token) + "' is not a finite decimal number");
        }
        return Double.parseDouble(token);
    }

    public static long parseId(String token, String name, long low, long high, long requestId)
            throws BadLineException {
        if (!ID.matcher(token).matches()) {
            throw new BadLineException("bad_request", requestId,
                    name + ": '" + clip(token) + "' is not a decimal integer");
        }
        long value;
        try {
            value = Long.parseLong(token);
        } catch (NumberFormatException e) {
            value = -1;
        }
        if (value < low || value > high) {
            throw new BadLineException("bad_request", requestId,
                    name + " " + clip(token) + " outside [" + low + ", " + high + "]");
        }
        return value;
    }

    /** Lower and upper limit of parameter {@code index} in canonical order. */
    public static double[] limits(int index) {
        if (index < 3) {
            return new double[] {TRANSLATIONAL_STIFFNESS_MIN, TRANSLATIONAL_STIFFNESS_MAX};
        }
        if (index < 6) {
            return new double[] {ROTATIONAL_STIFFNESS_MIN, ROTATIONAL_STIFFNESS_MAX};
        }
        return new double[] {DAMPING_RATIO_MIN, DAMPING_RATIO_MAX};
    }

    /** Check one parameter against its range (same tolerance as the PC: 1e-9 x max(1, upper limit)). */
    public static void checkParameter(int index, double value, long requestId)
            throws BadLineException {
        double[] range = limits(index);
        double tolerance = 1e-9 * Math.max(1.0, range[1]);
        if (Double.isNaN(value) || Double.isInfinite(value)
                || value < range[0] - tolerance || value > range[1] + tolerance) {
            throw new BadLineException("invalid_parameters", requestId,
                    PARAMETER_NAMES[index] + " = " + value + " outside [" + range[0] + ", "
                    + range[1] + "]");
        }
    }

    /**
     * Parse the fields of a RUN line (fields[0] is "RUN") and check every range again.
     *
     * @throws BadLineException code bad_request (grammar) or invalid_parameters (ranges)
     */
    public static TrialSpec parseRun(String[] fields) throws BadLineException {
        long rid = leadingId(fields);
        if (fields.length != 13) {
            throw new BadLineException("bad_request", rid,
                    "RUN needs 12 fields, got " + (fields.length - 1));
        }
        rid = parseId(fields[1], "request_id", 1, MAX_REQUEST_ID, rid);
        long trialId = parseId(fields[2], "trial_id", 0, Long.MAX_VALUE, rid);
        String peg = fields[3];
        boolean known = false;
        for (String name : PEGS) {
            known |= name.equals(peg);
        }
        if (!known) {
            throw new BadLineException("invalid_parameters", rid, "unknown peg '" + clip(peg)
                    + "'");
        }
        double timeout;
        double[] values = new double[8];
        try {
            timeout = parseNumber(fields[4], "timeout_s", rid);
            for (int i = 0; i < 8; i++) {
                values[i] = parseNumber(fields[5 + i], PARAMETER_NAMES[i], rid);
            }
        } catch (BadLineException e) {
            throw new BadLineException("invalid_parameters", rid, e.getMessage());
        }
        if (!(timeout > 0.0 && timeout <= MAX_TRIAL_TIMEOUT_S)) {
            throw new BadLineException("invalid_parameters", rid,
                    "timeout_s " + timeout + " outside (0, " + MAX_TRIAL_TIMEOUT_S + "]");
        }
        for (int i = 0; i < 8; i++) {
            checkParameter(i, values[i], rid);
        }
        return new TrialSpec(rid, trialId, peg, timeout, values);
    }

    /** The request id a refusal of {@code fields} carries: field 1 if it is a valid id, else 0. */
    public static long leadingId(String[] fields) {
        if (fields.length > 1 && ID.matcher(fields[1]).matches()) {
            try {
                long value = Long.parseLong(fields[1]);
                return value <= MAX_REQUEST_ID ? value : 0;
            } catch (NumberFormatException e) {
                return 0;
            }
        }
        return 0;
    }

    /** One parsed client request: PING, PONG, STATUS, ABORT or RUN. */
    public static final class Request {
        public final String verb;
        public final long requestId;
        /** ABORT: the id of the RUN to stop. */
        public final long runId;
        /** RUN: the validated trial. */
        public final TrialSpec trial;

        Request(String verb, long requestId, long runId, TrialSpec trial) {
            this.verb = verb;
            this.requestId = requestId;
            this.runId = runId;
            this.trial = trial;
        }
    }

    /**
     * Parse one line from the client after the handshake (the rules the fake server follows
     * too, so both answer every line alike; protocol section 4).
     *
     * @throws BadLineException bad_request (grammar) or invalid_parameters (RUN ranges)
     */
    public static Request parseRequest(String line) throws BadLineException {
        for (int i = 0; i < line.length(); i++) {
            char c = line.charAt(i);
            if (c < 0x20 || c > 0x7e) {
                throw new BadLineException("bad_request", 0, "control or non-ASCII character");
            }
        }
        String[] fields = line.split(" ", -1);
        String verb = fields[0];
        int expected;
        if (verb.equals("RUN")) {
            expected = 13;
        } else if (verb.equals("ABORT")) {
            expected = 3;
        } else if (verb.equals("PING") || verb.equals("PONG") || verb.equals("STATUS")) {
            expected = 2;
        } else {
            throw new BadLineException("bad_request", 0,
                    "unknown or unexpected verb '" + clip(verb) + "'");
        }
        long rid = leadingId(fields);
        boolean empty = false;
        for (String field : fields) {
            empty |= field.length() == 0;
        }
        if (fields.length != expected || empty) {
            throw new BadLineException("bad_request", rid, verb + " needs " + (expected - 1)
                    + " single-space-separated fields, got " + (fields.length - 1));
        }
        if (verb.equals("RUN")) {
            TrialSpec spec = parseRun(fields);
            return new Request(verb, spec.requestId, 0, spec);
        }
        long id = parseId(fields[1], "request_id", 1, MAX_REQUEST_ID, 0);
        long runId = verb.equals("ABORT") ? parseId(fields[2], "run_id", 1, MAX_REQUEST_ID, id)
                : 0;
        return new Request(verb, id, runId, null);
    }

    /** Null if {@code secret} is a usable shared secret, else what is wrong (never the value). */
    public static String checkSecret(String secret) {
        if (secret == null || secret.length() == 0) {
            return "no secret configured";
        }
        if (!SECRET.matcher(secret).matches()) {
            return "the secret must be 16 to 64 characters of A-Z a-z 0-9 _ . : = / + -";
        }
        return null;
    }

    /**
     * The shared secret from the environment: the file named by PEGIMP_SUNRISE_SECRET_FILE
     * (first line, surrounding white space removed), else PEGIMP_SUNRISE_SECRET.
     */
    public static String secretFromEnvironment() throws java.io.IOException {
        String path = System.getenv("PEGIMP_SUNRISE_SECRET_FILE");
        if (path != null && path.length() > 0) {
            java.io.BufferedReader in = new java.io.BufferedReader(new java.io.InputStreamReader(
                    new java.io.FileInputStream(path), "US-ASCII"));
            try {
                String first = in.readLine();
                return first == null ? "" : first.trim();
            } finally {
                in.close();
            }
        }
        String value = System.getenv("PEGIMP_SUNRISE_SECRET");
        return value == null ? null : value.trim();
    }

    /** US-ASCII bytes of {@code text} (other characters become '?'). */
    public static byte[] asciiBytes(String text) {
        byte[] data = new byte[text.length()];
        for (int i = 0; i < text.length(); i++) {
            char c = text.charAt(i);
            data[i] = (byte) (c < 0x80 ? c : '?');
        }
        return data;
    }

    /** Format a measurement: Double.toString (locale independent), NaN as "nan". */
    public static String meas(double value) {
        if (Double.isNaN(value) || Double.isInfinite(value)) {
            return "nan";
        }
        return Double.toString(value);
    }

    /** Format a finite number (non-finite values become 0.0; callers pass finite values). */
    public static String num(double value) {
        return Double.isNaN(value) || Double.isInfinite(value) ? "0.0" : Double.toString(value);
    }

    /** Replace every character outside printable ASCII by '?' and cut to 400 characters. */
    public static String text(String value) {
        if (value == null) {
            return "";
        }
        StringBuilder out = new StringBuilder(Math.min(value.length(), 400));
        for (int i = 0; i < value.length() && out.length() < 400; i++) {
            char c = value.charAt(i);
            out.append(c >= 0x20 && c <= 0x7e ? c : '?');
        }
        return out.toString();
    }

    /** Turn any text into a valid token ("none" when empty). */
    public static String token(String value) {
        if (value == null || value.length() == 0) {
            return "none";
        }
        String cleaned = NON_TOKEN.matcher(value).replaceAll("_");
        return cleaned.length() > 64 ? cleaned.substring(0, 64) : cleaned;
    }

    public static String error(long requestId, String code, String message) {
        String detail = text(message);
        return "ERROR " + requestId + " " + code + (detail.length() > 0 ? " " + detail : "");
    }

    public static String sample(long requestId, double tS, double fx, double fy, double fz,
                                double tx, double ty, double tz, double zM) {
        return "W " + requestId + " " + num(tS) + " " + meas(fx) + " " + meas(fy) + " "
                + meas(fz) + " " + meas(tx) + " " + meas(ty) + " " + meas(tz) + " " + meas(zM);
    }

    private static String clip(String token) {
        return text(token.length() > 32 ? token.substring(0, 32) : token);
    }
}
