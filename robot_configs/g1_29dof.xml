<!--
  Unitree G1 29-DoF (rev 1.0) for bat-deploy: the project's own self-contained MuJoCo scene.

  Written from the robot's published physical parameters: link masses, centres of mass, principal
  inertias and their orientation, joint frames, axes and position limits, reflected rotor inertia
  (armature), joint friction loss (0.1 Nm on every actuated joint, no viscous damping) and the
  parallel-linkage limits of the ankles. There are no meshes: collision geometry is the usual
  primitive set (seven capsules under each sole, limb capsules, a pelvis sphere, three torso capsules
  and a head capsule) and visual geometry is a set of massless primitives sketching each link.

  Conventions
    * Units: m, kg, rad, s, N, Nm. Joint order in the file = motor (DDS) order of
      robot_configs/g1_29dof.py JOINT_NAMES; one torque motor per joint in the same order.
    * Every link carries an explicit <inertial>, so geoms never contribute mass (density 0).
    * Geom groups: 1 = visual shells (massless, no contact), 3 = collision primitives, 2 = floor.
    * Joint classes are named after the actuator that drives the joint and carry its armature and
      its torque limit (actuatorfrcrange); axes and ranges are written on each joint.
    * Physics: 200 Hz (timestep 5 ms), Newton solver. PD control is computed outside the model (the
      runtime writes torques into ctrl every physics step), so actuators are plain motors with
      ctrlrange = the motor's torque limit.

  tests/test_robot_config.py compiles this file and checks it against g1_29dof_physics.json.
-->
<mujoco model="g1_29dof">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.005" solver="Newton" iterations="50" ls_iterations="50"/>

  <statistic center="0 0 0.6" extent="1.8"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="135" elevation="-15"/>
    <quality shadowsize="4096"/>
  </visual>

  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.45 0.6 0.75" rgb2="0.05 0.05 0.1"
             width="256" height="1536"/>
    <texture name="tiles" type="2d" builtin="checker" mark="edge" rgb1="0.25 0.28 0.32"
             rgb2="0.18 0.2 0.24" markrgb="0.7 0.7 0.7" width="256" height="256"/>
    <material name="floor_tiles" texture="tiles" texuniform="true" texrepeat="4 4" reflectance="0.15"/>
    <material name="shell_light" rgba="0.78 0.78 0.8 1"/>
    <material name="shell_dark" rgba="0.16 0.16 0.18 1"/>
    <material name="shell_joint" rgba="0.35 0.36 0.4 1"/>
  </asset>

  <default>
    <!-- ankle linkage half-planes (see <tendon> below); stiff, narrow-margin limits -->
    <default class="ankle_workspace">
      <tendon limited="true" range="-100 0.13708" solreflimit="0.003 1" solimplimit="0.99 0.999 0.0005 0 2"/>
    </default>
    <default class="g1">
      <geom contype="0" conaffinity="0" density="0"/>
      <joint frictionloss="0.1" damping="0" solimplimit="0.97 0.995 0.001"/>
      <site group="5" size="0.01" rgba="0.9 0.1 0.1 1"/>

      <!-- actuator families: armature (kg m^2) and torque limit (Nm) -->
      <default class="m7520_14">
        <joint armature="0.01017752004" actuatorfrcrange="-88 88"/>
      </default>
      <default class="m7520_22">
        <joint armature="0.025101925" actuatorfrcrange="-139 139"/>
      </default>
      <default class="m5020">
        <joint armature="0.003609725" actuatorfrcrange="-25 25"/>
      </default>
      <default class="m4010">
        <joint armature="0.00425" actuatorfrcrange="-5 5"/>
      </default>
      <!-- ankles and waist roll/pitch: two 5020 motors through a parallel linkage -->
      <default class="m5020_pair">
        <joint armature="0.00721945" actuatorfrcrange="-50 50"/>
      </default>

      <default class="shell">
        <geom group="1" material="shell_light"/>
        <default class="shell_dark">
          <geom material="shell_dark"/>
        </default>
        <default class="shell_joint">
          <geom material="shell_joint"/>
        </default>
      </default>
      <default class="hull">
        <geom group="3" contype="1" conaffinity="1" rgba="0.2 0.6 0.2 0.3"/>
        <default class="sole">
          <geom type="capsule" size="0.01"/>
        </default>
      </default>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0 0 3" dir="0 0 -1" directional="true" diffuse="0.7 0.7 0.7" castshadow="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="floor_tiles" group="2"/>

    <body name="pelvis" pos="0 0 0.793" childclass="g1">
      <freejoint name="floating_base_joint"/>
      <inertial pos="0 0 -0.07605" quat="1 0 -0.000399148 0" mass="3.813"
                diaginertia="0.010549 0.0093089 0.0079184"/>
      <geom name="pelvis_collision" class="hull" type="sphere" size="0.07" pos="0 0 -0.08"/>
      <geom class="shell_dark" type="capsule" size="0.05" fromto="0 -0.075 -0.095 0 0.075 -0.095"/>
      <geom class="shell" type="box" size="0.05 0.07 0.03" pos="-0.01 0 -0.04"/>
      <site name="imu_in_pelvis" pos="0.04525 0 -0.08339"/>
      <site name="pelvis" pos="0 0 0"/>

      <!-- ============================== left leg ============================== -->
      <body name="left_hip_pitch_link" pos="0 0.064452 -0.1027">
        <inertial pos="0.002741 0.047791 -0.02606" quat="0.954862 0.293964 0.0302556 0.030122" mass="1.35"
                  diaginertia="0.00181517 0.00153422 0.00116212"/>
        <joint name="left_hip_pitch_joint" class="m7520_14" axis="0 1 0" range="-2.5307 2.8798"/>
        <geom class="shell_joint" type="cylinder" size="0.042 0.025" pos="0 0.03 -0.012" zaxis="0 1 0"/>
        <body name="left_hip_roll_link" pos="0 0.052 -0.030465" quat="0.996179 0 -0.0873386 0">
          <inertial pos="0.029812 -0.001045 -0.087934" quat="0.977808 -1.97119e-05 0.205576 -0.0403793"
                    mass="1.52" diaginertia="0.00254986 0.00241169 0.00148755"/>
          <joint name="left_hip_roll_joint" class="m7520_22" axis="1 0 0" range="-0.5236 2.9671"/>
          <geom name="left_thigh" class="hull" type="capsule" size="0.05" fromto="0.02 0 0 0.02 0 -0.2"/>
          <geom class="shell" type="capsule" size="0.052" fromto="0.02 0 -0.01 0.022 0 -0.11"/>
          <body name="left_hip_yaw_link" pos="0.025001 0 -0.12412">
            <inertial pos="-0.057709 -0.010981 -0.15078" quat="0.600598 0.15832 0.223482 0.751181"
                      mass="1.702" diaginertia="0.00776166 0.00717575 0.00160139"/>
            <joint name="left_hip_yaw_joint" class="m7520_14" axis="0 0 1" range="-2.7576 2.7576"/>
            <geom class="shell" type="capsule" size="0.048" fromto="-0.01 0 -0.02 -0.07 0.002 -0.16"/>
            <body name="left_knee_link" pos="-0.078273 0.0021489 -0.17734" quat="0.996179 0 0.0873386 0">
              <inertial pos="0.005457 0.003964 -0.12074" quat="0.923418 -0.0327699 0.0158246 0.382067"
                        mass="1.932" diaginertia="0.0113804 0.0112778 0.00146458"/>
              <joint name="left_knee_joint" class="m7520_22" axis="0 1 0" range="-0.087267 2.8798"/>
              <geom name="left_shin" class="hull" type="capsule" size="0.04" fromto="0.02 0 0 0.02 0 -0.25"/>
              <geom class="shell_joint" type="cylinder" size="0.045 0.035" zaxis="0 1 0"/>
              <geom class="shell" type="capsule" size="0.038" fromto="0.015 0 -0.04 0.005 0 -0.27"/>
              <body name="left_ankle_pitch_link" pos="0 -9.4445e-05 -0.30001">
                <inertial pos="-0.007269 0 0.011137" quat="0.603053 0.369225 0.369225 0.603053" mass="0.074"
                          diaginertia="1.89e-05 1.40805e-05 6.9195e-06"/>
                <joint name="left_ankle_pitch_joint" class="m5020_pair" axis="0 1 0" range="-0.87267 0.5236"/>
                <geom class="shell_joint" type="cylinder" size="0.018 0.022" zaxis="0 1 0"/>
                <body name="left_ankle_roll_link" pos="0 0 -0.017558">
                  <inertial pos="0.026505 0 -0.016425" quat="-0.000481092 0.728482 -0.000618967 0.685065"
                            mass="0.608" diaginertia="0.00167218 0.0016161 0.000217621"/>
                  <joint name="left_ankle_roll_joint" class="m5020_pair" axis="1 0 0" range="-0.2618 0.2618"/>
                  <site name="left_foot" pos="0 0 0"/>
                  <!-- sole: seven capsules of 1 cm radius, 2.5 cm below the ankle-roll axis -->
                  <geom name="left_foot1_collision" class="sole" fromto="0.1 -0.026 -0.025 0.05 -0.027 -0.025"/>
                  <geom name="left_foot2_collision" class="sole" fromto="-0.044 -0.018 -0.025 0.123 -0.018 -0.025"/>
                  <geom name="left_foot3_collision" class="sole" fromto="-0.052 -0.01 -0.025 0.13 -0.01 -0.025"/>
                  <geom name="left_foot4_collision" class="sole" fromto="-0.054 0 -0.025 0.132 0 -0.025"/>
                  <geom name="left_foot5_collision" class="sole" fromto="-0.052 0.01 -0.025 0.13 0.01 -0.025"/>
                  <geom name="left_foot6_collision" class="sole" fromto="-0.044 0.018 -0.025 0.123 0.018 -0.025"/>
                  <geom name="left_foot7_collision" class="sole" fromto="0.1 0.026 -0.025 0.05 0.026 -0.025"/>
                  <geom class="shell_dark" type="box" size="0.094 0.036 0.011" pos="0.039 0 -0.024"/>
                  <geom class="shell" type="box" size="0.035 0.03 0.01" pos="0.01 0 -0.005"/>
                  <!-- massless-in-practice marker 3.7 cm below the ankle: sole height for sampling -->
                  <body name="left_foot_contact_point" pos="0 0 -0.037">
                    <inertial pos="0 0 0" mass="0.001" diaginertia="1e-06 1e-06 1e-06"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- ============================== right leg ============================= -->
      <body name="right_hip_pitch_link" pos="0 -0.064452 -0.1027">
        <inertial pos="0.002741 -0.047791 -0.02606" quat="0.954862 -0.293964 0.0302556 -0.030122" mass="1.35"
                  diaginertia="0.00181517 0.00153422 0.00116212"/>
        <joint name="right_hip_pitch_joint" class="m7520_14" axis="0 1 0" range="-2.5307 2.8798"/>
        <geom class="shell_joint" type="cylinder" size="0.042 0.025" pos="0 -0.03 -0.012" zaxis="0 1 0"/>
        <body name="right_hip_roll_link" pos="0 -0.052 -0.030465" quat="0.996179 0 -0.0873386 0">
          <inertial pos="0.029812 0.001045 -0.087934" quat="0.977808 1.97119e-05 0.205576 0.0403793"
                    mass="1.52" diaginertia="0.00254986 0.00241169 0.00148755"/>
          <joint name="right_hip_roll_joint" class="m7520_22" axis="1 0 0" range="-2.9671 0.5236"/>
          <geom name="right_thigh" class="hull" type="capsule" size="0.05" fromto="0.02 0 0 0.02 0 -0.2"/>
          <geom class="shell" type="capsule" size="0.052" fromto="0.02 0 -0.01 0.022 0 -0.11"/>
          <body name="right_hip_yaw_link" pos="0.025001 0 -0.12412">
            <inertial pos="-0.057709 0.010981 -0.15078" quat="0.751181 0.223482 0.15832 0.600598"
                      mass="1.702" diaginertia="0.00776166 0.00717575 0.00160139"/>
            <joint name="right_hip_yaw_joint" class="m7520_14" axis="0 0 1" range="-2.7576 2.7576"/>
            <geom class="shell" type="capsule" size="0.048" fromto="-0.01 0 -0.02 -0.07 -0.002 -0.16"/>
            <body name="right_knee_link" pos="-0.078273 -0.0021489 -0.17734" quat="0.996179 0 0.0873386 0">
              <!-- the published right-knee inertia is not an exact mirror of the left one; kept as published -->
              <inertial pos="0.005457 -0.003964 -0.12074" quat="0.923439 0.0345276 0.0116333 -0.382012"
                        mass="1.932" diaginertia="0.011374 0.0112843 0.00146452"/>
              <joint name="right_knee_joint" class="m7520_22" axis="0 1 0" range="-0.087267 2.8798"/>
              <geom name="right_shin" class="hull" type="capsule" size="0.04" fromto="0.02 0 0 0.02 0 -0.25"/>
              <geom class="shell_joint" type="cylinder" size="0.045 0.035" zaxis="0 1 0"/>
              <geom class="shell" type="capsule" size="0.038" fromto="0.015 0 -0.04 0.005 0 -0.27"/>
              <body name="right_ankle_pitch_link" pos="0 9.4445e-05 -0.30001">
                <inertial pos="-0.007269 0 0.011137" quat="0.603053 0.369225 0.369225 0.603053" mass="0.074"
                          diaginertia="1.89e-05 1.40805e-05 6.9195e-06"/>
                <joint name="right_ankle_pitch_joint" class="m5020_pair" axis="0 1 0" range="-0.87267 0.5236"/>
                <geom class="shell_joint" type="cylinder" size="0.018 0.022" zaxis="0 1 0"/>
                <body name="right_ankle_roll_link" pos="0 0 -0.017558">
                  <inertial pos="0.026505 0 -0.016425" quat="0.000481092 0.728482 0.000618967 0.685065"
                            mass="0.608" diaginertia="0.00167218 0.0016161 0.000217621"/>
                  <joint name="right_ankle_roll_joint" class="m5020_pair" axis="1 0 0" range="-0.2618 0.2618"/>
                  <site name="right_foot" pos="0 0 0"/>
                  <!-- right sole as published: the two inner capsules are 8 mm, the rest 1 cm -->
                  <geom name="right_foot1_collision" class="sole" fromto="0.1 -0.026 -0.025 0.05 -0.026 -0.025"/>
                  <geom name="right_foot2_collision" class="sole" size="0.008"
                        fromto="-0.044 -0.018 -0.025 0.123 -0.018 -0.025"/>
                  <geom name="right_foot3_collision" class="sole" fromto="-0.052 -0.01 -0.025 0.13 -0.01 -0.025"/>
                  <geom name="right_foot4_collision" class="sole" fromto="-0.054 0 -0.025 0.132 0 -0.025"/>
                  <geom name="right_foot5_collision" class="sole" fromto="-0.052 0.01 -0.025 0.13 0.01 -0.025"/>
                  <geom name="right_foot6_collision" class="sole" size="0.008"
                        fromto="-0.044 0.018 -0.025 0.123 0.018 -0.025"/>
                  <geom name="right_foot7_collision" class="sole" fromto="0.1 0.026 -0.025 0.05 0.026 -0.025"/>
                  <geom class="shell_dark" type="box" size="0.094 0.036 0.011" pos="0.039 0 -0.024"/>
                  <geom class="shell" type="box" size="0.035 0.03 0.01" pos="0.01 0 -0.005"/>
                  <body name="right_foot_contact_point" pos="0 0 -0.037">
                    <inertial pos="0 0 0" mass="0.001" diaginertia="1e-06 1e-06 1e-06"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- ============================ waist and torso ========================= -->
      <body name="waist_yaw_link">
        <inertial pos="0.003494 0.000233 0.018034" quat="0.289697 0.591001 -0.337795 0.672821" mass="0.214"
                  diaginertia="0.000163531 0.000107714 0.000102205"/>
        <joint name="waist_yaw_joint" class="m7520_14" axis="0 0 1" range="-2.618 2.618"/>
        <geom class="shell_joint" type="cylinder" size="0.045 0.02" pos="0 0 0.015"/>
        <body name="waist_roll_link" pos="-0.0039635 0 0.044">
          <inertial pos="0 2.3e-05 0" quat="0.5 0.5 -0.5 0.5" mass="0.086"
                    diaginertia="8.245e-06 7.079e-06 6.339e-06"/>
          <joint name="waist_roll_joint" class="m5020_pair" axis="1 0 0" range="-0.52 0.52"/>
          <geom class="shell_joint" type="cylinder" size="0.02 0.03" zaxis="1 0 0"/>
          <body name="torso_link">
            <inertial pos="0.00203158 0.000339683 0.184568" quat="0.999803 -6.03319e-05 0.0198256 0.00131986"
                      mass="7.818" diaginertia="0.121847 0.109825 0.0273735"/>
            <joint name="waist_pitch_joint" class="m5020_pair" axis="0 1 0" range="-0.52 0.52"/>
            <geom name="torso_collision1" class="hull" type="capsule" size="0.073"
                  fromto="0.005 -0.032 0.22 0.005 0.032 0.22"/>
            <geom name="torso_collision2" class="hull" type="capsule" size="0.07"
                  fromto="0.005 -0.028 0.13 0.005 0.028 0.13"/>
            <geom name="torso_collision3" class="hull" type="capsule" size="0.065"
                  fromto="0.005 -0.02 0.06 0.005 0.02 0.06"/>
            <geom name="head_collision" class="hull" type="capsule" size="0.068" fromto="0.01 0 0.41 0.01 0 0.42"/>
            <geom class="shell" type="box" size="0.07 0.1 0.1" pos="0 0 0.17"/>
            <geom class="shell" type="capsule" size="0.06" fromto="0 -0.09 0.26 0 0.09 0.26"/>
            <geom class="shell_dark" type="cylinder" size="0.03 0.04" pos="0.005 0 0.32"/>
            <geom class="shell_dark" type="sphere" size="0.065" pos="0.01 0 0.415"/>
            <site name="imu_in_torso" pos="-0.03959 -0.00224 0.14792"/>
            <site name="mid360" pos="0.0002835 0.00003 0.41618" quat="0.00000094 -0.99979404 0.00004632 0.02029493"/>

            <!-- ============================ left arm ============================ -->
            <body name="left_shoulder_pitch_link" pos="0.0039563 0.10022 0.24778"
                  quat="0.990264 0.139201 1.38722e-05 -9.86868e-05">
              <inertial pos="0 0.035892 -0.011628" quat="0.654152 0.0130458 -0.326267 0.68225" mass="0.718"
                        diaginertia="0.000465864 0.000432842 0.000406394"/>
              <joint name="left_shoulder_pitch_joint" class="m5020" axis="0 1 0" range="-3.0892 2.6704"/>
              <geom class="shell_joint" type="cylinder" size="0.03 0.025" pos="0 0.04 -0.01" zaxis="0 1 0"/>
              <body name="left_shoulder_roll_link" pos="0 0.038 -0.013831" quat="0.990268 -0.139172 0 0">
                <inertial pos="-0.000227 0.00727 -0.063243" quat="0.701256 -0.0196223 -0.00710317 0.712604"
                          mass="0.643" diaginertia="0.000691311 0.000618011 0.000388977"/>
                <joint name="left_shoulder_roll_joint" class="m5020" axis="1 0 0" range="-1.5882 2.2515"/>
                <geom class="shell_joint" type="cylinder" size="0.03 0.015" pos="-0.004 0.006 -0.053"/>
                <body name="left_shoulder_yaw_link" pos="0 0.00624 -0.1032">
                  <inertial pos="0.010773 -0.002949 -0.072009" quat="0.716879 -0.0964829 -0.0679942 0.687134"
                            mass="0.734" diaginertia="0.00106187 0.00103217 0.000400661"/>
                  <joint name="left_shoulder_yaw_joint" class="m5020" axis="0 0 1" range="-2.618 2.618"/>
                  <geom name="left_shoulder_yaw_collision" class="hull" type="capsule" size="0.035"
                        fromto="0 0 -0.08 0 0 0.05"/>
                  <geom class="shell" type="capsule" size="0.034" fromto="0 0 -0.075 0 0 0.03"/>
                  <body name="left_elbow_link" pos="0.015783 0 -0.080518">
                    <inertial pos="0.064956 0.004454 -0.010062" quat="0.541765 0.636132 0.388821 0.388129"
                              mass="0.6" diaginertia="0.000443035 0.000421612 0.000259353"/>
                    <joint name="left_elbow_joint" class="m5020" axis="0 1 0" range="-1.0472 2.0944"/>
                    <geom name="left_elbow_yaw_collision" class="hull" type="capsule" size="0.035"
                          fromto="-0.01 0 -0.01 0.12 0 -0.01"/>
                    <geom class="shell" type="capsule" size="0.032" fromto="0 0 -0.01 0.1 0 -0.01"/>
                    <body name="left_wrist_roll_link" pos="0.1 0.00188791 -0.01">
                      <inertial pos="0.0171394 0.000537591 4.8864e-07" quat="0.575338 0.411667 -0.574906 0.411094"
                                mass="0.085445" diaginertia="5.48211e-05 4.96646e-05 3.57798e-05"/>
                      <joint name="left_wrist_roll_joint" class="m5020" axis="1 0 0" range="-1.97222 1.97222"/>
                      <geom class="shell_joint" type="cylinder" size="0.028 0.018" pos="0.018 0 0" zaxis="1 0 0"/>
                      <body name="left_wrist_pitch_link" pos="0.038 0 0">
                        <inertial pos="0.0229999 -0.00111685 -0.00111658" quat="0.249998 0.661363 0.293036 0.643608"
                                  mass="0.48405" diaginertia="0.000430353 0.000429873 0.000164648"/>
                        <joint name="left_wrist_pitch_joint" class="m4010" axis="0 1 0" range="-1.61443 1.61443"/>
                        <geom class="shell_joint" type="box" size="0.022 0.025 0.025" pos="0.022 0 0"/>
                        <body name="left_wrist_yaw_link" pos="0.046 0 0">
                          <inertial pos="0.0708244 0.000191745 0.00161742" quat="0.510571 0.526295 0.468078 0.493188"
                                    mass="0.254576" diaginertia="0.000646113 0.000559993 0.000147566"/>
                          <joint name="left_wrist_yaw_joint" class="m4010" axis="0 0 1" range="-1.61443 1.61443"/>
                          <geom name="left_hand_collision" class="hull" type="capsule" size="0.05"
                                fromto="0.05 0 0 0.1 0 0"/>
                          <geom class="shell_dark" type="capsule" size="0.04" fromto="0.04 0 0 0.1 0 0"/>
                          <site name="left_palm" pos="0.08 0 0"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>

            <!-- ============================ right arm =========================== -->
            <body name="right_shoulder_pitch_link" pos="0.0039563 -0.10021 0.24778"
                  quat="0.990264 -0.139201 1.38722e-05 9.86868e-05">
              <inertial pos="0 -0.035892 -0.011628" quat="0.68225 -0.326267 0.0130458 0.654152" mass="0.718"
                        diaginertia="0.000465864 0.000432842 0.000406394"/>
              <joint name="right_shoulder_pitch_joint" class="m5020" axis="0 1 0" range="-3.0892 2.6704"/>
              <geom class="shell_joint" type="cylinder" size="0.03 0.025" pos="0 -0.04 -0.01" zaxis="0 1 0"/>
              <body name="right_shoulder_roll_link" pos="0 -0.038 -0.013831" quat="0.990268 0.139172 0 0">
                <inertial pos="-0.000227 -0.00727 -0.063243" quat="0.712604 -0.00710317 -0.0196223 0.701256"
                          mass="0.643" diaginertia="0.000691311 0.000618011 0.000388977"/>
                <joint name="right_shoulder_roll_joint" class="m5020" axis="1 0 0" range="-2.2515 1.5882"/>
                <geom class="shell_joint" type="cylinder" size="0.03 0.015" pos="-0.004 -0.006 -0.053"/>
                <body name="right_shoulder_yaw_link" pos="0 -0.00624 -0.1032">
                  <inertial pos="0.010773 0.002949 -0.072009" quat="0.687134 -0.0679942 -0.0964829 0.716879"
                            mass="0.734" diaginertia="0.00106187 0.00103217 0.000400661"/>
                  <joint name="right_shoulder_yaw_joint" class="m5020" axis="0 0 1" range="-2.618 2.618"/>
                  <geom name="right_shoulder_yaw_collision" class="hull" type="capsule" size="0.035"
                        fromto="0 0 -0.08 0 0 0.05"/>
                  <geom class="shell" type="capsule" size="0.034" fromto="0 0 -0.075 0 0 0.03"/>
                  <body name="right_elbow_link" pos="0.015783 0 -0.080518">
                    <inertial pos="0.064956 -0.004454 -0.010062" quat="0.388129 0.388821 0.636132 0.541765"
                              mass="0.6" diaginertia="0.000443035 0.000421612 0.000259353"/>
                    <joint name="right_elbow_joint" class="m5020" axis="0 1 0" range="-1.0472 2.0944"/>
                    <geom name="right_elbow_yaw_collision" class="hull" type="capsule" size="0.035"
                          fromto="-0.01 0 -0.01 0.12 0 -0.01"/>
                    <geom class="shell" type="capsule" size="0.032" fromto="0 0 -0.01 0.1 0 -0.01"/>
                    <body name="right_wrist_roll_link" pos="0.1 -0.00188791 -0.01">
                      <inertial pos="0.0171394 -0.000537591 4.8864e-07" quat="0.411667 0.575338 -0.411094 0.574906"
                                mass="0.085445" diaginertia="5.48211e-05 4.96646e-05 3.57798e-05"/>
                      <joint name="right_wrist_roll_joint" class="m5020" axis="1 0 0" range="-1.97222 1.97222"/>
                      <geom class="shell_joint" type="cylinder" size="0.028 0.018" pos="0.018 0 0" zaxis="1 0 0"/>
                      <body name="right_wrist_pitch_link" pos="0.038 0 0">
                        <inertial pos="0.0229999 0.00111685 -0.00111658" quat="0.643608 0.293036 0.661363 0.249998"
                                  mass="0.48405" diaginertia="0.000430353 0.000429873 0.000164648"/>
                        <joint name="right_wrist_pitch_joint" class="m4010" axis="0 1 0" range="-1.61443 1.61443"/>
                        <geom class="shell_joint" type="box" size="0.022 0.025 0.025" pos="0.022 0 0"/>
                        <body name="right_wrist_yaw_link" pos="0.046 0 0">
                          <inertial pos="0.0708244 -0.000191745 0.00161742" quat="0.493188 0.468078 0.526295 0.510571"
                                    mass="0.254576" diaginertia="0.000646113 0.000559993 0.000147566"/>
                          <joint name="right_wrist_yaw_joint" class="m4010" axis="0 0 1" range="-1.61443 1.61443"/>
                          <geom name="right_hand_collision" class="hull" type="capsule" size="0.05"
                                fromto="0.05 0 0 0.1 0 0"/>
                          <geom class="shell_dark" type="capsule" size="0.04" fromto="0.04 0 0 0.1 0 0"/>
                          <site name="right_palm" pos="0.08 0 0"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!--
    Sole-floor contacts are explicit pairs (stiffer and with their own friction); every other collision
    primitive meets the floor through the default filter with the floor's default contact parameters.
  -->
  <contact>
    <pair name="floor_left_foot1" geom1="left_foot1_collision" geom2="floor" solref="0.01 1" friction="0.8 0.8"/>
    <pair name="floor_left_foot2" geom1="left_foot2_collision" geom2="floor" solref="0.01 1" friction="0.8 0.8"/>
    <pair name="floor_left_foot3" geom1="left_foot3_collision" geom2="floor" solref="0.01 1" friction="0.8 0.8"/>
    <pair name="floor_left_foot4" geom1="left_foot4_collision" geom2="floor" solref="0.01 1" friction="0.8 0.8"/>
    <pair name="floor_left_foot5" geom1="left_foot5_collision" geom2="floor" solref="0.01 1" friction="0.8 0.8"/>
    <pair name="floor_left_foot6" geom1="left_foot6_collision" geom2="floor" solref="0.01 1" friction="0.8 0.8"/>
    <pair name="floor_left_foot7" geom1="left_foot7_collision" geom2="floor" solref="0.01 1" friction="0.8 0.8"/>
    <pair name="floor_right_foot1" geom1="right_foot1_collision" geom2="floor" solref="0.01 1" friction="0.8 0.8"/>
    <pair name="floor_right_foot2" geom1="right_foot2_collision" geom2="floor" solref="0.01 1" friction="0.8 0.8"/>
    <pair name="floor_right_foot3" geom1="right_foot3_collision" geom2="floor" solref="0.01 1" friction="0.8 0.8"/>
    <pair name="floor_right_foot4" geom1="right_foot4_collision" geom2="floor" solref="0.01 1" friction="0.8 0.8"/>
    <pair name="floor_right_foot5" geom1="right_foot5_collision" geom2="floor" solref="0.01 1" friction="0.8 0.8"/>
    <pair name="floor_right_foot6" geom1="right_foot6_collision" geom2="floor" solref="0.01 1" friction="0.8 0.8"/>
    <pair name="floor_right_foot7" geom1="right_foot7_collision" geom2="floor" solref="0.01 1" friction="0.8 0.8"/>
  </contact>

  <!--
    Ankle workspace. Each ankle is driven by two motors through push rods, which bounds combinations of
    pitch p and roll r more tightly than the two joint ranges do. The four half-planes per ankle are
    fixed tendons  c_r * r + c_p * p <= upper  (0.2618 rad = 15 deg):
      +-0.2618 r + 0.2618 p <= 0.13708   (toe-up side)
      +-0.14967 r - 0.2618 p <= 0.22846  (toe-down side)
  -->
  <tendon>
    <fixed name="left_ankle_toe_up_a" class="ankle_workspace">
      <joint joint="left_ankle_roll_joint" coef="-0.2618"/>
      <joint joint="left_ankle_pitch_joint" coef="0.2618"/>
    </fixed>
    <fixed name="left_ankle_toe_up_b" class="ankle_workspace">
      <joint joint="left_ankle_roll_joint" coef="0.2618"/>
      <joint joint="left_ankle_pitch_joint" coef="0.2618"/>
    </fixed>
    <fixed name="left_ankle_toe_down_a" class="ankle_workspace" range="-100 0.22846">
      <joint joint="left_ankle_roll_joint" coef="-0.14967"/>
      <joint joint="left_ankle_pitch_joint" coef="-0.2618"/>
    </fixed>
    <fixed name="left_ankle_toe_down_b" class="ankle_workspace" range="-100 0.22846">
      <joint joint="left_ankle_roll_joint" coef="0.14967"/>
      <joint joint="left_ankle_pitch_joint" coef="-0.2618"/>
    </fixed>
    <fixed name="right_ankle_toe_up_a" class="ankle_workspace">
      <joint joint="right_ankle_roll_joint" coef="-0.2618"/>
      <joint joint="right_ankle_pitch_joint" coef="0.2618"/>
    </fixed>
    <fixed name="right_ankle_toe_up_b" class="ankle_workspace">
      <joint joint="right_ankle_roll_joint" coef="0.2618"/>
      <joint joint="right_ankle_pitch_joint" coef="0.2618"/>
    </fixed>
    <fixed name="right_ankle_toe_down_a" class="ankle_workspace" range="-100 0.22846">
      <joint joint="right_ankle_roll_joint" coef="-0.14967"/>
      <joint joint="right_ankle_pitch_joint" coef="-0.2618"/>
    </fixed>
    <fixed name="right_ankle_toe_down_b" class="ankle_workspace" range="-100 0.22846">
      <joint joint="right_ankle_roll_joint" coef="0.14967"/>
      <joint joint="right_ankle_pitch_joint" coef="-0.2618"/>
    </fixed>
  </tendon>

  <!--
    One torque motor per joint, in motor (DDS) order, named like its joint; ctrlrange is the motor's
    torque limit (Nm). Note: the hip-roll joints are driven by the 7520-22 motor (139 Nm). Some published
    G1 models give the hip-roll actuator a +-88 Nm ctrlrange; here it is 139 Nm like the knee, matching
    the joint's actuatorfrcrange and the joint table's effort limit.
  -->
  <actuator>
    <motor name="left_hip_pitch_joint" joint="left_hip_pitch_joint" ctrlrange="-88 88"/>
    <motor name="left_hip_roll_joint" joint="left_hip_roll_joint" ctrlrange="-139 139"/>
    <motor name="left_hip_yaw_joint" joint="left_hip_yaw_joint" ctrlrange="-88 88"/>
    <motor name="left_knee_joint" joint="left_knee_joint" ctrlrange="-139 139"/>
    <motor name="left_ankle_pitch_joint" joint="left_ankle_pitch_joint" ctrlrange="-50 50"/>
    <motor name="left_ankle_roll_joint" joint="left_ankle_roll_joint" ctrlrange="-50 50"/>
    <motor name="right_hip_pitch_joint" joint="right_hip_pitch_joint" ctrlrange="-88 88"/>
    <motor name="right_hip_roll_joint" joint="right_hip_roll_joint" ctrlrange="-139 139"/>
    <motor name="right_hip_yaw_joint" joint="right_hip_yaw_joint" ctrlrange="-88 88"/>
    <motor name="right_knee_joint" joint="right_knee_joint" ctrlrange="-139 139"/>
    <motor name="right_ankle_pitch_joint" joint="right_ankle_pitch_joint" ctrlrange="-50 50"/>
    <motor name="right_ankle_roll_joint" joint="right_ankle_roll_joint" ctrlrange="-50 50"/>
    <motor name="waist_yaw_joint" joint="waist_yaw_joint" ctrlrange="-88 88"/>
    <motor name="waist_roll_joint" joint="waist_roll_joint" ctrlrange="-50 50"/>
    <motor name="waist_pitch_joint" joint="waist_pitch_joint" ctrlrange="-50 50"/>
    <motor name="left_shoulder_pitch_joint" joint="left_shoulder_pitch_joint" ctrlrange="-25 25"/>
    <motor name="left_shoulder_roll_joint" joint="left_shoulder_roll_joint" ctrlrange="-25 25"/>
    <motor name="left_shoulder_yaw_joint" joint="left_shoulder_yaw_joint" ctrlrange="-25 25"/>
    <motor name="left_elbow_joint" joint="left_elbow_joint" ctrlrange="-25 25"/>
    <motor name="left_wrist_roll_joint" joint="left_wrist_roll_joint" ctrlrange="-25 25"/>
    <motor name="left_wrist_pitch_joint" joint="left_wrist_pitch_joint" ctrlrange="-5 5"/>
    <motor name="left_wrist_yaw_joint" joint="left_wrist_yaw_joint" ctrlrange="-5 5"/>
    <motor name="right_shoulder_pitch_joint" joint="right_shoulder_pitch_joint" ctrlrange="-25 25"/>
    <motor name="right_shoulder_roll_joint" joint="right_shoulder_roll_joint" ctrlrange="-25 25"/>
    <motor name="right_shoulder_yaw_joint" joint="right_shoulder_yaw_joint" ctrlrange="-25 25"/>
    <motor name="right_elbow_joint" joint="right_elbow_joint" ctrlrange="-25 25"/>
    <motor name="right_wrist_roll_joint" joint="right_wrist_roll_joint" ctrlrange="-25 25"/>
    <motor name="right_wrist_pitch_joint" joint="right_wrist_pitch_joint" ctrlrange="-5 5"/>
    <motor name="right_wrist_yaw_joint" joint="right_wrist_yaw_joint" ctrlrange="-5 5"/>
  </actuator>

  <!--
    Pelvis IMU (the lowstate IMU): orientation body-to-world, angular velocity and specific force in the
    IMU frame. Torso IMU (rt/secondary_imu): orientation and angular velocity.
  -->
  <sensor>
    <framequat name="imu_pelvis_quat" objtype="site" objname="imu_in_pelvis"/>
    <gyro name="imu_pelvis_gyro" site="imu_in_pelvis"/>
    <accelerometer name="imu_pelvis_acc" site="imu_in_pelvis"/>
    <framequat name="imu_torso_quat" objtype="site" objname="imu_in_torso"/>
    <gyro name="imu_torso_gyro" site="imu_in_torso"/>
  </sensor>
</mujoco>
