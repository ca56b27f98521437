# SENTINEL parameters (ROS 2 parameter file).
# Profile 'paper'. Load with `sentinel ... --params FILE` or a ROS 2 launch file.
sentinel:
  ros__parameters:
    profile: "paper"  # the profile this file was made from
    calibration: ""  # sentinel calibrate; empty = the profile's values; else what they were learned from
    topics:
      scan: "/scan"  # SPEC 4.1; sensor_msgs/LaserScan input (best-effort)
      depth: "/camera/depth/image_rect_raw"  # SPEC 4.1; sensor_msgs/Image depth input; empty string = LiDAR-only
      camera_info: "/camera/depth/camera_info"  # SPEC 4.1
      odometry: "/odometry/filtered"  # SPEC 4.1
      tf: "/tf"  # SPEC 4.1
      tf_static: "/tf_static"  # SPEC 4.1
      scan_adapted: "/scan_adapted"  # SPEC 4.1
      r_geo: "/sentinel/r_geo"  # SPEC 4.1
      r_cross: "/sentinel/r_cross"  # SPEC 4.1
      reliability: "/sentinel/reliability"  # SPEC 4.1
      diagnostics: "/diagnostics"  # SPEC 4.1
    geometric:
      alpha: 0.6  # [-]; paper eq. 3; weight of the validity ratio v in R_geo
      var_max: 2.0  # [m^2]; paper eq. 2; range variance at which the variance score s reaches 0
      override_range_limits: false  # SPEC 2.1; use r_min/r_max below instead of the message's
      r_min: 0.0  # [m]; SPEC 2.1; valid iff r_min < b (when overridden)
      r_max: 100.0  # [m]; SPEC 2.1; valid iff b < r_max (when overridden)
      variance_model: "absolute"  # paper eq. 2 (absolute); issue 8; dispersion in s: absolute = var(b) [m^2] vs var_max; log = var(ln b), relative = var(b)/mean(b)^2, both vs rel_var_max
      rel_var_max: 3.2  # [-]; issue 8: var_max x median var(ln b) / median var(b) of the clean paper arena; dimensionless dispersion at which s reaches 0 (log, relative)
      validity_floor: 1.0  # [-]; issue 8 (1 = paper); validity term = min(1, v / validity_floor)
    cross_modal:
      enabled: true  # SPEC 2.2; false = LiDAR-only mode (R = R_geo)
      rate_hz: 5.0  # [Hz]; paper 4.B; maximum rate of R_cross updates
      depth_window: 3  # [px]; SPEC 2.2; odd side of the median window
      agree_threshold: 0.3  # [m]; paper eq. 4
      n_min: 10  # [beams]; paper eq. 4; below this R_cross = 0
      min_z: 0.1  # [m]; SPEC 2.2; points with z <= min_z not comparable
      sync_tolerance_s: 0.1  # [s]; SPEC 2.2; max |t_scan - t_depth| for pairing
      stale_s: 1.0  # [s]; SPEC 2.2; a held R_cross older than this counts as 0
    extrinsic:
      source: "tf_static"  # SPEC 2.2; where T_cam<-laser comes from
      fallback_to_parameters: false  # issue 4; use the values below when /tf_static lacks the chain
      laser_frame: ""  # empty = the scans' frame_id
      camera_frame: ""  # empty = the CameraInfo's frame_id
      camera_in_laser_xyz: [0.0, 0.0, 0.0]  # [m]; camera optical frame origin in the laser frame
      camera_in_laser_rpy: [0.0, 0.0, 0.0]  # [rad]; camera optical frame orientation in the laser frame
    watchdog:
      enabled: true  # paper 4.B
      timeout_s: 1.0  # [s]; paper 4.B; no scan for this long -> R_geo = 0, reason timeout
      period_s: 0.0  # [s]; SPEC 2.1; watchdog emission period; 0 = scan_time, else median spacing
      timeout_periods: 0.0  # [periods]; issue 8 (0 = paper); timeout = max(timeout_s, timeout_periods x nominal period)
    adaptation:
      enabled: false  # issue 8; limit of s = max(configured limit, margin x learned baseline)
      warmup_s: 30.0  # [s]; issue 8; baseline = median dispersion of the accepted scans of warm-up
      tau_s: 0.0  # [s]; issue 8; after warm-up: time constant of a slow robust baseline; 0 = frozen
      margin: 8.0  # [-]; issue 8: paper var_max / median clean arena variance; learned limit = margin x baseline
      freeze_below_cross: 0.6  # [-]; issue 8; no learning while a camera's R_cross is below this
      freeze_below_validity: 0.5  # [-]; issue 8; no learning from scans with validity below this
      freeze_when_degraded: true  # issue 8; after warm-up, learn only from scans the gate passed
    fusion:
      beta: 0.69  # [-]; paper eq. 5 (its corridor table implies 0.5); weight of R_geo in R
    gate:
      pass_above: 0.6  # [-]; paper eq. 6
      reject_below: 0.3  # [-]; paper eq. 6
      reject_after: 5  # [frames]; paper 4.B; consecutive R < reject_below frames that enter REJECT
      restore_after: 10  # [frames]; paper 4.B; consecutive R > pass_above frames that leave REJECT
      noise_sigma: 0.05  # [m]; SPEC 2.4; std of the Gaussian noise added in DEGRADED
      seed: 0  # [-]; seed of the degradation noise generator
      reject_output: "inf"  # SPEC 2.4; what REJECT publishes
    live:
      domain_id: 0  # ROS_DOMAIN_ID
      status_period_s: 5.0  # [s]; period of the one-line status on stderr
      no_publisher_after_s: 5.0  # [s]; warn when no /scan publisher matched after this
