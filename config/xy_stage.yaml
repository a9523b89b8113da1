# xy_stage parameters, SI units; defaults are the paper's rig.
xy_stage:
  ros__parameters:
    backend: sim  # what moves the stage; one of 'sim', 'daq', 'manual'
    soft_x_m: 0.0  # stage x of the soft sample; [-1, 1] m
    soft_y_m: 0.0  # stage y of the soft sample; [-1, 1] m
    hard_x_m: 0.005  # stage x of the hard reference; [-1, 1] m
    hard_y_m: 0.0  # stage y of the hard reference; [-1, 1] m
    settle_s: 0.2  # wait after a move before answering; [0, 600] s
    z_settle_s: 0.002  # wait after a z-only move (approach step) before answering; [0, 600] s
    move_timeout_s: 10.0  # longest move: the simulated plant's answer, the DAQ write; [0.1, 600] s
    device: Dev1  # daq: NI-DAQmx device of the stage's AO channels; a string
    x_channel: Dev1/ao1  # daq: AO channel of the stage x input (e.g. Dev1/ao1); a string
    y_channel: ""  # daq: AO channel of the stage y input; empty = no y axis; a string
    stage_gain_m_per_v: 0.001  # daq: stage travel per AO volt (x and y); [1e-09, 1] m/V
    ao_min_v: -10.0  # daq: AO range minimum of the stage channels; [-10, 10] V
    ao_max_v: 10.0  # daq: AO range maximum of the stage channels; [-10, 10] V
    grpc_address: ""  # daq: NI gRPC Device Server host:port; empty = local; a string
    initial_z_m: 0.0  # stage z (sample height) at start-up; [-0.01, 0.01] m
    z_min_m: -0.0001  # lowest stage z (sample lowered: largest gap); [-0.01, 0.01] m
    z_max_m: 0.0001  # highest stage z (sample raised toward the tip); [-0.01, 0.01] m
    max_speed_m_per_s: 2e-05  # fastest z move (a request's max_speed_m_per_s is capped by it); [1e-12, 1] m/s
    park_z_m: 0.0  # safe z: at shutdown a stage above it moves down to it (tip withdrawn); [-0.01, 0.01] m
    z_channel: ""  # daq: AO channel of the z positioner; empty = no z axis; a string
    z_gain_m_per_v: 1e-05  # daq: z positioner travel per AO volt; [1e-12, 1] m/V
    confirm_timeout_s: 300.0  # manual: how long to wait for the operator's confirmation; [1, 3600] s
