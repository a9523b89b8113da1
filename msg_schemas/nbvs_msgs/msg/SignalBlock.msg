# One block of uniformly sampled float64 samples of one signal of one run.
# Consumers check first_sample_index for gaps: a block whose first index is not the
# previous block's first index + its length means lost samples, and the run fails.
std_msgs/Header header
string run_id                 # unique per played waveform, e.g. "s20261214T014500-it03-soft"
string signal                 # "command", "photodiode", "deflection", "force"
string unit                   # SI unit of data: "V", "m" or "N"
string surface                # "soft" or "hard": the surface the run was played on
uint64 first_sample_index     # index of data[0] within the run (0 = first sample of the ramp)
uint64 record_start_index     # index of the first sample of the record (after ramp + pre-roll)
uint64 record_length          # number of samples in the record
float64 sample_rate_hz        # sample rate of data (Hz)
uint32 block_index            # 0, 1, 2, ... within the run
bool last                     # true on the final block of the run
float64[] data
