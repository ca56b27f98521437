# Optical materials for the sentinel-slam simulator.
#
# Per material and sensor band, the probabilities of what ONE interaction of a ray with the surface
# does, as piecewise-linear functions of the angle of incidence (degrees, 0 = normal incidence):
#   diffuse   a true return from this surface (range = distance to it, plus noise)
#   transmit  the ray passes through and continues to whatever lies behind
#   specular  the ray folds (mirror law) and goes on; a return from what it then meets is reported
#             at the folded path length, i.e. a ghost point behind the surface
#   scatter   a spurious range, uniform in scatter_range x the distance (multipath / noise cloud)
#   drop      no return at all
# Each row must sum to 1 (checked on load). Knots given as one number apply at every angle.
# sigma_scale multiplies the sensor's own noise; noise grows as 1/cos(theta)^sigma_cos_power
# (capped at sigma_cos_cap); depth bands use power 0 ([E] stereo depth noise is modelled by
# range alone, z^2, as Keselman et al.). fade_m: [start, end] range over which drop rises to 1 (weak returns).
#
# Bands: lidar785 = RPLidar A2M12/A1 (~785 nm laser triangulation), also used for the YDLidar X4
# (~793 nm); ir850 = RealSense D435i active IR stereo (850 nm projector); visible = passive
# visible-light stereo. A band written `ir850@paper` is the variant used when a run's depth model is
# `paper` (the paper's claim that the D435i measures mirror and shiny surfaces correctly); the plain
# `ir850` entry is the literature behaviour (ghosts and holes) used with depth model `literature`.
#
# Source tags: [S] sourced (datasheets, papers and driver issues named in the entry), [E] engineering estimate,
# [C] chosen to express a behaviour the paper reports (material-level only: nothing here is per
# tile, per run or per condition).

materials:
  cardboard:
    description: opaque white cardboard (the arena walls)
    failure_surface: false
    lidar785:
      angles_deg: [0, 75, 90]
      diffuse: [0.99, 0.99, 0.80]
      drop: [0.01, 0.01, 0.20]
      sigma_scale: 1.0
      source: "[E] 0.99 true return, 0.8 past 75 deg grazing; white
        surfaces reach the A2M12's 12 m [S datasheet], so no range fade inside the arena"
    ir850:
      angles_deg: [0, 75, 90]
      sigma_cos_power: 0
      diffuse: [0.98, 0.98, 0.70]
      drop: [0.02, 0.02, 0.30]
      sigma_scale: 1.0
      source: "[E] 0.98 valid depth, 0.3 holes at grazing angles"
    visible:
      angles_deg: [0, 75, 90]
      sigma_cos_power: 0
      diffuse: [0.90, 0.90, 0.60]
      drop: [0.10, 0.10, 0.40]
      source: "[E] plain white card is weakly textured for passive stereo: more holes than IR"

  painted_wall:
    description: painted plaster (corridor and room walls)
    failure_surface: false
    lidar785:
      angles_deg: [0, 75, 90]
      diffuse: [0.985, 0.985, 0.75]
      drop: [0.015, 0.015, 0.25]
      fade_m: [10.0, 14.0]
      source: "[E] like cardboard; light grey paint fades out near the A2M12's 12 m rating [S]"
    ir850:
      angles_deg: [0, 75, 90]
      sigma_cos_power: 0
      diffuse: [0.97, 0.97, 0.70]
      drop: [0.03, 0.03, 0.30]
      fade_m: [8.0, 10.0]
      source: "[E] D435i depth degrades past ~8-10 m [S Intel datasheet range]"
    visible:
      angles_deg: [0, 75, 90]
      sigma_cos_power: 0
      diffuse: [0.90, 0.90, 0.60]
      drop: [0.10, 0.10, 0.40]
      source: "[E]"

  glass:
    description: 0.5 mm clear glass pane (the paper's glass condition)
    failure_surface: true
    lidar785:
      angles_deg: [0, 4, 6, 65, 75, 90]
      diffuse: [0.80, 0.80, 0.03, 0.03, 0.03, 0.03]
      transmit: [0.00, 0.00, 0.85, 0.85, 0.60, 0.60]
      specular: [0.00, 0.00, 0.05, 0.05, 0.30, 0.30]
      drop: [0.20, 0.20, 0.07, 0.07, 0.07, 0.07]
      sigma_scale: 1.0
      source: "[S/E] after Koch et al. 2017 (surface point near normal,
        point behind otherwise, reflected ghost rising with Fresnel reflectance past ~70 deg);
        Tibebu et al. 2021 (glass largely invisible). Knots at 4/6 deg and 65/75 deg smooth the
        table's 5 and 70 deg steps"
    ir850:
      angles_deg: [0, 8, 12, 90]
      sigma_cos_power: 0
      diffuse: [0.02, 0.02, 0.02, 0.02]
      transmit: [0.30, 0.30, 0.75, 0.75]
      specular: [0.08, 0.08, 0.08, 0.08]
      drop: [0.60, 0.60, 0.15, 0.15]
      sigma_scale: 1.5
      source: "[S/E] librealsense#3961 (the 850 nm projector sees through glass: depth behind);
        Nature Comms 2023 s41467-023-42678-5 (mirage depth of the reflected scene); projector
        hot-spot hole near normal incidence [E]. The paper's 'shared IR blind spot' agrees"
    visible:
      angles_deg: [0, 90]
      sigma_cos_power: 0
      diffuse: [0.70, 0.70]
      transmit: [0.20, 0.20]
      drop: [0.10, 0.10]
      source: "[E] visible stereo matches dust, edges and reflections on the pane, so it mostly
        reports the pane itself (the sensor-independence test case)"

  acrylic:
    description: clear acrylic (PMMA) sheet, 2-3 mm (the paper's corridor validation)
    failure_surface: true
    lidar785:
      angles_deg: [0, 4, 6, 65, 75, 90]
      diffuse: [0.75, 0.75, 0.04, 0.04, 0.04, 0.04]
      transmit: [0.00, 0.00, 0.82, 0.82, 0.58, 0.58]
      specular: [0.00, 0.00, 0.05, 0.05, 0.30, 0.30]
      drop: [0.25, 0.25, 0.09, 0.09, 0.08, 0.08]
      source: "[E] like glass (n = 1.49 vs 1.52 gives near-identical Fresnel reflectance); a
        thicker sheet loses a little more of the transmitted beam"
    ir850:
      angles_deg: [0, 8, 12, 90]
      sigma_cos_power: 0
      diffuse: [0.03, 0.03, 0.03, 0.03]
      transmit: [0.30, 0.30, 0.72, 0.72]
      specular: [0.08, 0.08, 0.08, 0.08]
      drop: [0.59, 0.59, 0.17, 0.17]
      sigma_scale: 1.5
      source: "[E] as glass (librealsense#3961 reports clear plastic alike)"
    visible:
      angles_deg: [0, 90]
      sigma_cos_power: 0
      diffuse: [0.65, 0.65]
      transmit: [0.25, 0.25]
      drop: [0.10, 0.10]
      source: "[E]"

  mirror:
    description: glass mirror (the paper's mirror condition)
    failure_surface: true
    lidar785:
      angles_deg: [0, 2, 4, 90]
      diffuse: [0.50, 0.50, 0.00, 0.00]
      specular: [0.00, 0.00, 0.85, 0.85]
      drop: [0.50, 0.50, 0.15, 0.15]
      sigma_scale: 1.0
      source: "[S/E] near normal incidence the beam comes straight back
        (true range half the time, else saturated: no return); otherwise it folds and the sensor
        reports the folded path (Koch et al.; Li/Zhao/Schwertfeger 2024 ghost points;
        slam_toolbox#198 flipped reflected fragments)"
    ir850:
      angles_deg: [0, 90]
      sigma_cos_power: 0
      diffuse: [0.05, 0.05]
      specular: [0.65, 0.65]
      drop: [0.30, 0.30]
      sigma_scale: 1.5
      source: "[S/E] literature behaviour: the projector pattern is mirrored, depth shows the
        virtual (reflected) scene or holes (Nature Comms 2023; librealsense issues)"
    ir850@paper:
      angles_deg: [0, 90]
      sigma_cos_power: 0
      diffuse: [0.97, 0.97]
      drop: [0.03, 0.03]
      sigma_scale: 1.0
      source: "[C] the paper's claim (Sec. 4): the D435i measures mirror surfaces correctly, so
        R_cross detects reflective failures. Used when the run's depth model is 'paper'"
    visible:
      angles_deg: [0, 90]
      sigma_cos_power: 0
      diffuse: [0.10, 0.10]
      specular: [0.80, 0.80]
      drop: [0.10, 0.10]
      source: "[E] passive stereo matches the reflected scene: virtual depth"

  foil:
    description: shining metallic paper (the paper's 'shining' condition)
    failure_surface: true
    lidar785:
      angles_deg: [0, 90]
      diffuse: [0.60, 0.60]
      specular: [0.10, 0.10]
      scatter: [0.10, 0.10]
      drop: [0.20, 0.20]
      sigma_scale: 3.0
      scatter_range: [0.0, 1.0]
      source: "[S/E] crumpled foil returns noisily (3 cm), partly
        mirror-like, with multipath spurious ranges in front of it (ifm3d#232, ouster-sdk#61) and
        many no-returns on low-return spots (rplidar_ros#13)"
    ir850:
      angles_deg: [0, 90]
      sigma_cos_power: 0
      diffuse: [0.40, 0.40]
      specular: [0.10, 0.10]
      scatter: [0.10, 0.10]
      drop: [0.40, 0.40]
      sigma_scale: 4.0
      source: "[S/E] librealsense#10229: glare hides the projector dots, unstable or missing depth"
    ir850@paper:
      angles_deg: [0, 90]
      sigma_cos_power: 0
      diffuse: [0.95, 0.95]
      drop: [0.05, 0.05]
      sigma_scale: 1.5
      source: "[C] the paper's claim: the D435i measures shiny paper correctly. Used when the
        run's depth model is 'paper'"
    visible:
      angles_deg: [0, 90]
      sigma_cos_power: 0
      diffuse: [0.70, 0.70]
      specular: [0.10, 0.10]
      drop: [0.20, 0.20]
      sigma_scale: 2.0
      source: "[E] crumpled foil is richly textured for passive stereo"

  black_matte:
    description: matte black surface (low reflectivity; not used by the shipped worlds)
    failure_surface: false
    lidar785:
      angles_deg: [0, 75, 90]
      diffuse: [0.97, 0.97, 0.60]
      drop: [0.03, 0.03, 0.40]
      fade_m: [7.0, 10.0]
      source: "[S] A2M12 reaches ~10 m on black vs 12 m on white (datasheet)"
    ir850:
      angles_deg: [0, 90]
      sigma_cos_power: 0
      diffuse: [0.90, 0.90]
      drop: [0.10, 0.10]
      fade_m: [4.0, 6.0]
      source: "[E]"
    visible:
      angles_deg: [0, 90]
      sigma_cos_power: 0
      diffuse: [0.50, 0.50]
      drop: [0.50, 0.50]
      source: "[E] textureless"
