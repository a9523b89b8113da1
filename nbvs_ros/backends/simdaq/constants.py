"""DAQmx enum values and attribute ids the simulated device understands.

Enum values: ``nidaqmx/constants.py`` (nidaqmx 1.7.0; the same numbers as ``NIDAQmx.h``).
Attribute ids: the property getters/setters of the library, e.g. ``timing.samp_clk_rate``
is ``_interpreter.get_timing_attribute_double(self._handle, 0x1344)`` in
``nidaqmx/task/_timing.py``; each id below names the file and property it comes from.
"""

from __future__ import annotations

# -- enums (nidaqmx/constants.py) ------------------------------------------------------------
FINITE = 10178  # AcquisitionType.FINITE
CONTINUOUS = 10123  # AcquisitionType.CONTINUOUS
ALLOW_REGENERATION = 10097  # RegenerationMode.ALLOW_REGENERATION (DAQmx default)
DONT_ALLOW_REGENERATION = 10158  # RegenerationMode.DONT_ALLOW_REGENERATION
CHAN_AI = 10100  # ChannelType.ANALOG_INPUT
CHAN_AO = 10102  # ChannelType.ANALOG_OUTPUT
USAGE_VOLTAGE = 10322  # UsageTypeAI.VOLTAGE == UsageTypeAO.VOLTAGE
VOLTS = 10348  # VoltageUnits.VOLTS
TERM_DEFAULT = -1  # TerminalConfiguration.DEFAULT
TERM_RSE = 10083
TERM_NRSE = 10078
TERM_DIFF = 10106
TERM_PSEUDO_DIFF = 12529
TERMINAL_CONFIGS = (TERM_DEFAULT, TERM_RSE, TERM_NRSE, TERM_DIFF, TERM_PSEUDO_DIFF)
RISING = 10280  # Edge.RISING
FALLING = 10171  # Edge.FALLING
SAMPLE_CLOCK = 10388  # SampleTimingType.SAMPLE_CLOCK
ON_DEMAND = 10390  # SampleTimingType.ON_DEMAND
TRIG_DIGITAL_EDGE = 10150  # TriggerType.DIGITAL_EDGE
TRIG_NONE = 10230  # TriggerType.NONE
X_SERIES_DAQ = 15858  # ProductCategory.X_SERIES_DAQ
GROUP_BY_CHANNEL = 0  # FillMode / data layout
GROUP_BY_SCAN_NUMBER = 1
# TaskMode (TaskControl)
TASK_START, TASK_STOP, TASK_VERIFY, TASK_COMMIT, TASK_RESERVE, TASK_UNRESERVE, TASK_ABORT = range(7)
# CreateTask initialization_behavior (session_pb2 / nidaqmx_pb2)
INIT_AUTO, INIT_NEW, INIT_ATTACH = 0, 1, 2

# -- attribute ids ---------------------------------------------------------------------------
# system (nidaqmx/system/system.py, system/_collections/device_collection.py)
SYS_DRIVER_MAJOR = 0x1272  # System._major_version
SYS_DRIVER_MINOR = 0x1923  # System._minor_version
SYS_DRIVER_UPDATE = 0x2F22  # System._update_version
SYS_DEV_NAMES = 0x193B  # DeviceCollection.device_names
# device (nidaqmx/system/device.py)
DEV_PRODUCT_TYPE = 0x631  # Device.product_type
DEV_IS_SIMULATED = 0x22CA  # Device.is_simulated
DEV_PRODUCT_CATEGORY = 0x29A9  # Device.product_category
DEV_AI_MAX_SINGLE_RATE = 0x298C  # Device.ai_max_single_chan_rate
DEV_AI_MAX_MULTI_RATE = 0x298D  # Device.ai_max_multi_chan_rate
DEV_AO_MAX_RATE = 0x2997  # Device.ao_max_rate
DEV_AI_VOLTAGE_RNGS = 0x2990  # Device.ai_voltage_rngs
DEV_AO_VOLTAGE_RNGS = 0x299B  # Device.ao_voltage_rngs
# task (nidaqmx/task/_task.py)
TASK_NAME = 0x1276  # Task.name
TASK_CHANNELS = 0x1273  # Task.channel_names / Channel._all_channels_name
TASK_NUM_CHANS = 0x2181  # Task.number_of_channels
TASK_DEVICES = 0x230E  # Task.devices
TASK_NUM_DEVICES = 0x29BA  # Task.number_of_devices
# channel (nidaqmx/task/channels/_channel.py, _ai_channel.py, _ao_channel.py)
CHAN_TYPE = 0x187F  # Channel.chan_type
CHAN_PHYSICAL = 0x18F5  # Channel.physical_channel
CHAN_DESCR = 0x1926  # Channel.description
AI_MAX = 0x17DD  # AIChannel.ai_max
AI_MIN = 0x17DE  # AIChannel.ai_min
AI_RNG_HIGH = 0x1815  # AIChannel.ai_rng_high
AI_RNG_LOW = 0x1816  # AIChannel.ai_rng_low
AI_TERM_CFG = 0x1097  # AIChannel.ai_term_cfg
AI_MEAS_TYPE = 0x0695  # AIChannel.ai_meas_type
AI_VOLTAGE_UNITS = 0x1094  # AIChannel.ai_voltage_units
AO_MAX = 0x1186  # AOChannel.ao_max
AO_MIN = 0x1187  # AOChannel.ao_min
AO_DAC_RNG_HIGH = 0x182E  # AOChannel.ao_dac_rng_high
AO_DAC_RNG_LOW = 0x182D  # AOChannel.ao_dac_rng_low
AO_OUTPUT_TYPE = 0x1108  # AOChannel.ao_output_type
AO_VOLTAGE_UNITS = 0x1184  # AOChannel.ao_voltage_units
# timing (nidaqmx/task/_timing.py)
SAMP_CLK_RATE = 0x1344  # Timing.samp_clk_rate
SAMP_CLK_SRC = 0x1852  # Timing.samp_clk_src
SAMP_CLK_ACTIVE_EDGE = 0x1301  # Timing.samp_clk_active_edge
SAMP_CLK_MAX_RATE = 0x22C8  # Timing.samp_clk_max_rate
SAMP_QUANT_SAMP_MODE = 0x1300  # Timing.samp_quant_samp_mode
SAMP_QUANT_SAMP_PER_CHAN = 0x1310  # Timing.samp_quant_samp_per_chan
SAMP_TIMING_TYPE = 0x1347  # Timing.samp_timing_type
# triggers (nidaqmx/task/triggering/_start_trigger.py)
START_TRIG_TYPE = 0x1393  # StartTrigger.trig_type
START_TRIG_DIG_EDGE_SRC = 0x1407  # StartTrigger.dig_edge_src
START_TRIG_DIG_EDGE_EDGE = 0x1404  # StartTrigger.dig_edge_edge
# write (nidaqmx/task/_out_stream.py)
WRITE_REGEN_MODE = 0x1453  # OutStream.regen_mode
WRITE_TOTAL_GENERATED = 0x192B  # OutStream.total_samp_per_chan_generated
WRITE_SPACE_AVAIL = 0x1460  # OutStream.space_avail
WRITE_CURR_WRITE_POS = 0x1458  # OutStream.curr_write_pos
WRITE_NUM_CHANS = 0x217E  # OutStream.num_chans
WRITE_RELATIVE_TO = 0x190C  # OutStream.relative_to
WRITE_WAIT_MODE = 0x22B1  # OutStream.wait_mode
# read (nidaqmx/task/_in_stream.py)
READ_CHANNELS_TO_READ = 0x1823  # InStream.channels_to_read
READ_AVAIL_SAMP_PER_CHAN = 0x1223  # InStream.avail_samp_per_chan
READ_TOTAL_ACQUIRED = 0x192A  # InStream.total_samp_per_chan_acquired
READ_CURR_READ_POS = 0x1221  # InStream.curr_read_pos
READ_ALL_AVAIL_SAMP = 0x1215  # InStream.read_all_avail_samp
READ_NUM_CHANS = 0x217B  # InStream.num_chans
READ_DEFAULT_NUM_SAMPS = 0x31E8  # Task._calculate_num_samps_per_chan (driver >= 24.5)
READ_RELATIVE_TO = 0x190A  # InStream.relative_to
READ_OFFSET = 0x190B  # InStream.offset
READ_WAIT_MODE = 0x2232  # InStream.wait_mode
# buffer (nidaqmx/task/_in_stream.py, _out_stream.py)
BUF_INPUT_SIZE = 0x186C  # InStream.input_buf_size
BUF_OUTPUT_SIZE = 0x186D  # OutStream.output_buf_size
BUF_OUTPUT_ONBRD_SIZE = 0x230B  # OutStream.output_onbrd_buf_size
