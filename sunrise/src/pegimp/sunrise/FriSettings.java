package pegimp.sunrise;

/**
 * FRI monitoring settings from the application's process data, checked before a session opens.
 * Plain Java (runs on the PC in the tests). An empty client address switches FRI off.
 */
final class FriSettings {
    static final String KEY_CLIENT_IP = "pegimp_fri_client_ip";
    static final String KEY_SEND_PERIOD_MS = "pegimp_fri_send_period_ms";
    static final String KEY_PORT_ON_REMOTE = "pegimp_fri_port_on_remote";
    static final String KEY_PORT_ON_CONTROLLER = "pegimp_fri_port_on_controller";
    /** FRI ports KUKA releases for FRI (and the range lbr_fri_ros2_stack accepts). */
    static final int MIN_PORT = 30200;
    static final int MAX_PORT = 30209;
    static final int AWAIT_SECONDS = 10;

    final String clientIp;
    final int sendPeriodMs;
    final int portOnRemote;
    final int portOnController;

    private FriSettings(String clientIp, int sendPeriodMs, int portOnRemote, int portOnController) {
        this.clientIp = clientIp;
        this.sendPeriodMs = sendPeriodMs;
        this.portOnRemote = portOnRemote;
        this.portOnController = portOnController;
    }

    /** The checked settings, or null when {@code clientIp} is null or empty (FRI off). */
    static FriSettings of(String clientIp, Integer sendPeriodMs, Integer portOnRemote,
                          Integer portOnController) {
        if (clientIp == null || clientIp.trim().isEmpty()) {
            return null;
        }
        String ip = clientIp.trim();
        if (!ip.matches("\\d{1,3}(\\.\\d{1,3}){3}") || ip.equals("0.0.0.0")
                || ip.startsWith("255.")) {
            throw new IllegalArgumentException(KEY_CLIENT_IP + " '" + ip
                    + "' is not the PC's IPv4 address");
        }
        for (String part : ip.split("\\.")) {
            if (Integer.parseInt(part) > 255) {
                throw new IllegalArgumentException(KEY_CLIENT_IP + " '" + ip
                        + "' is not an IPv4 address");
            }
        }
        int period = required(KEY_SEND_PERIOD_MS, sendPeriodMs);
        if (period != 1 && period != 2 && period != 5 && period != 10) {
            throw new IllegalArgumentException(KEY_SEND_PERIOD_MS + " = " + period
                    + " ms: FRI sends every 1, 2, 5 or 10 ms");
        }
        return new FriSettings(ip, period, port(KEY_PORT_ON_REMOTE, portOnRemote),
                port(KEY_PORT_ON_CONTROLLER, portOnController));
    }

    private static int required(String key, Integer value) {
        if (value == null) {
            throw new IllegalArgumentException("process data '" + key + "' missing: needed "
                    + "when " + KEY_CLIENT_IP + " is set");
        }
        return value.intValue();
    }

    private static int port(String key, Integer value) {
        int port = required(key, value);
        if (port < MIN_PORT || port > MAX_PORT) {
            throw new IllegalArgumentException(key + " = " + port + ": FRI uses ports "
                    + MIN_PORT + "-" + MAX_PORT);
        }
        return port;
    }

    @Override
    public String toString() {
        return "FRI monitoring to " + clientIp + ":" + portOnRemote + " every " + sendPeriodMs
                + " ms (controller port " + portOnController + ")";
    }

    /** Checks settings given as arguments (ip period remote controller); for the tests. */
    public static void main(String[] args) {
        try {
            FriSettings settings = of(args[0], Integer.valueOf(args[1]), Integer.valueOf(args[2]),
                    Integer.valueOf(args[3]));
            System.out.println(settings == null ? "FRI off" : settings.toString());
        } catch (IllegalArgumentException e) {
            System.out.println("refused: " + e.getMessage());
            System.exit(2);
        }
    }
}
