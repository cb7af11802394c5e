# Draws of the nominal behaviour: no error of any size, only a foot force noise of 0.01 N
# (1/500 of the default F/T noise; it moves nothing measurably). On a behaviour whose outcome
# is chaotic (docs/campaign.md, "One kind of error at a time") each seed is another draw of
# the nominal run, and the success rate over seeds is the behaviour's own, which one nominal
# run cannot tell: compare two versions of a task or a plan by it.
#   contactplan campaign TASK -n 12 --seed 1 --campaign docs/examples/campaign_draws.yaml
model: null
friction: null
placement: null
events: {push: null, slip: null, contact_loss: null}
sensors:
  imu_orientation_sigma: 0.0
  imu_gyro_sigma: 0.0
  imu_gyro_bias: 0.0
  imu_accel_sigma: 0.0
  imu_accel_bias: 0.0
  joint_position_sigma: 0.0
  joint_velocity_sigma: 0.0
  joint_torque_sigma: 0.0
  foot_force_sigma: 0.01
  foot_torque_sigma: 0.0
