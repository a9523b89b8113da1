# daq_rig parameters, SI units; defaults are the paper's rig.
daq_rig:
  ros__parameters:
    device: Dev1  # NI-DAQmx device name (NI MAX); a string
    ao_channel: Dev1/ao0  # AO channel to the piezo amplifier input; a string
    ai_channel: Dev1/ai0  # AI channel of the photodiode deflection signal; a string
    latency_ai_channel: Dev1/ai1  # AI channel wired to the AO output (loopback) for the latency probe; a string
    ao_min_v: -10.0  # lowest AO voltage (at the DAQ); [-10.5, 0] V
    ao_max_v: 10.0  # highest AO voltage (at the DAQ); [0, 10.5] V
    ai_min_v: -10.0  # AI range minimum; [-10.5, 10.5] V
    ai_max_v: 10.0  # AI range maximum; [-10.5, 10.5] V
    ai_terminal_config: DIFF  # AI terminal configuration; one of 'DEFAULT', 'DIFF', 'RSE', 'NRSE', 'PSEUDO_DIFF'
    amplifier_gain_v_per_v: 15.0  # piezo amplifier gain (V at the piezo per V at AO); [0.001, 10000] V/V
    sample_rate_hz: 50000.0  # AO/AI sample rate (one hardware clock); [1, 1e+07] Hz
    output_buffer_samples: 100000  # AO buffer; [16, 1e+08] samples
    input_buffer_samples: 100000  # AI buffer; [16, 1e+08] samples
    prefill_blocks: 4  # command blocks written before the tasks start (below the driver's window_blocks); [1, 999] blocks
    grpc_address: ""  # host:port of the NI gRPC Device Server (or nbvs sim-daq); empty = the local NI-DAQmx driver; a string
    read_timeout_s: 2.0  # wait for AI samples (and AO space) beyond their due time; [0.01, 600] s
    ramp_down_s: 0.05  # ramp to 0 V after a fault or the watchdog; [0, 10] s
    latency_probe_amplitude_v: 0.05  # AO amplitude of the start-up latency probe; 0 = skip; [0, 1] V
    latency_probe_samples: 2000  # length of the latency probe; [256, 1e+06] samples
    watchdog_s: 3.0  # ramp to 0 V when a run's commands stop this long; [0.05, 600] s
    max_acquire_rate_hz: 2000000.0  # highest sample rate of /nbvs/rig/acquire (the photodiode ADC: a DAQ's AI single-channel rate); [1, 1e+08] Hz
    max_acquire_samples: 2000000  # largest n_samples of /nbvs/rig/acquire (a simulated rig: also the most plant samples it simulates for one record); [1, 1e+08]
