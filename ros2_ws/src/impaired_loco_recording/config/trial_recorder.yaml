# Parameters of trial_recorder (impaired_loco_recording).
# Use: --ros-args --params-file config/trial_recorder.yaml, or -p output_dir:=bags/my_trial
trial_recorder:
  ros__parameters:
    # Bag directory to create (it must not exist); empty = bags/trial_<UTC timestamp> under the working directory.
    output_dir: ""
    # s between writes of the open chunk to disk: a recorder killed with SIGKILL loses at most this much of the
    # trial (trial_reindex rebuilds the bag's index). Read at start-up only.
    flush_period: 0.5
