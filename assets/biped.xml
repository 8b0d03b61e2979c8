<!--
  zmpwalk biped: the seed's scale (thigh and shank 0.5 m, hip height about 1.0 m).

  Floating base: the body `torso` (pelvis and upper body in one rigid body, 30 kg of the
  45 kg total). Per leg: hip yaw (z), hip roll (x), hip pitch (y), knee (y), ankle pitch (y),
  ankle roll (x); 12 joint motors, nothing actuates the free joint.
  Sign conventions: a positive pitch rotation about +y moves the distal link backward (-x), so a
  bent knee is positive and the standing pose has hip pitch < 0, knee > 0, ankle pitch < 0.
  Each sole is one box geom (0.22 x 0.12 x 0.04 m) on the body `left_foot`/`right_foot`; a box on
  the plane gives up to 4 contact points (its corners).
  Collision filter: robot geoms have contype=2 conaffinity=0 (they never collide with each other),
  the world (floor, terrain) has contype=1 conaffinity=2; every robot geom can touch the floor, so
  a fall (knee, torso on the ground) is detectable; when upright only the soles touch it.
-->
<mujoco model="zmpwalk_biped">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.0005" gravity="0 0 -9.81" integrator="implicitfast"/>

  <default>
    <joint damping="1.0" armature="0.05" limited="true"/>
    <geom contype="2" conaffinity="0" condim="3" friction="1.0 0.005 0.0001" rgba="0.7 0.7 0.75 1"/>
    <motor ctrllimited="true"/>
    <default class="sole">
      <geom type="box" size="0.11 0.06 0.02" rgba="0.3 0.3 0.35 1"/>
    </default>
  </default>

  <worldbody>
    <light pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="20 20 0.1" contype="1" conaffinity="2" rgba="0.8 0.85 0.8 1"/>

    <body name="torso" pos="0 0 1.0902">
      <freejoint name="root"/>
      <!-- pelvis (12 kg) and upper body (18 kg): most of the mass is in the trunk -->
      <geom name="pelvis" type="box" size="0.1 0.15 0.06" mass="12"/>
      <geom name="chest" type="box" size="0.1 0.15 0.2" pos="0 0 0.28" mass="18"/>

      <body name="left_thigh" pos="0 0.1 -0.05">
        <joint name="left_hip_yaw" axis="0 0 1" range="-0.8 0.8"/>
        <joint name="left_hip_roll" axis="1 0 0" range="-0.5 0.8"/>
        <joint name="left_hip_pitch" axis="0 1 0" range="-2.0 0.8"/>
        <geom name="left_thigh" type="capsule" fromto="0 0 0 0 0 -0.5" size="0.05" mass="4"/>
        <body name="left_shank" pos="0 0 -0.5">
          <joint name="left_knee" axis="0 1 0" range="-0.05 2.4"/>
          <geom name="left_shank" type="capsule" fromto="0 0 0 0 0 -0.5" size="0.04" mass="2.5"/>
          <body name="left_foot" pos="0 0 -0.5">
            <joint name="left_ankle_pitch" axis="0 1 0" range="-1.0 1.0"/>
            <joint name="left_ankle_roll" axis="1 0 0" range="-0.6 0.6"/>
            <geom name="left_sole" class="sole" pos="0.02 0 -0.04" mass="1"/>
            <site name="left_sole_center" pos="0.02 0 -0.06" size="0.01"/>
          </body>
        </body>
      </body>

      <body name="right_thigh" pos="0 -0.1 -0.05">
        <joint name="right_hip_yaw" axis="0 0 1" range="-0.8 0.8"/>
        <joint name="right_hip_roll" axis="1 0 0" range="-0.8 0.5"/>
        <joint name="right_hip_pitch" axis="0 1 0" range="-2.0 0.8"/>
        <geom name="right_thigh" type="capsule" fromto="0 0 0 0 0 -0.5" size="0.05" mass="4"/>
        <body name="right_shank" pos="0 0 -0.5">
          <joint name="right_knee" axis="0 1 0" range="-0.05 2.4"/>
          <geom name="right_shank" type="capsule" fromto="0 0 0 0 0 -0.5" size="0.04" mass="2.5"/>
          <body name="right_foot" pos="0 0 -0.5">
            <joint name="right_ankle_pitch" axis="0 1 0" range="-1.0 1.0"/>
            <joint name="right_ankle_roll" axis="1 0 0" range="-0.6 0.6"/>
            <geom name="right_sole" class="sole" pos="0.02 0 -0.04" mass="1"/>
            <site name="right_sole_center" pos="0.02 0 -0.06" size="0.01"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- torque limits [N m]: knee and hip pitch carry the body weight in a bent-knee stance -->
    <motor name="left_hip_yaw" joint="left_hip_yaw" ctrlrange="-100 100"/>
    <motor name="left_hip_roll" joint="left_hip_roll" ctrlrange="-200 200"/>
    <motor name="left_hip_pitch" joint="left_hip_pitch" ctrlrange="-250 250"/>
    <motor name="left_knee" joint="left_knee" ctrlrange="-300 300"/>
    <motor name="left_ankle_pitch" joint="left_ankle_pitch" ctrlrange="-150 150"/>
    <motor name="left_ankle_roll" joint="left_ankle_roll" ctrlrange="-100 100"/>
    <motor name="right_hip_yaw" joint="right_hip_yaw" ctrlrange="-100 100"/>
    <motor name="right_hip_roll" joint="right_hip_roll" ctrlrange="-200 200"/>
    <motor name="right_hip_pitch" joint="right_hip_pitch" ctrlrange="-250 250"/>
    <motor name="right_knee" joint="right_knee" ctrlrange="-300 300"/>
    <motor name="right_ankle_pitch" joint="right_ankle_pitch" ctrlrange="-150 150"/>
    <motor name="right_ankle_roll" joint="right_ankle_roll" ctrlrange="-100 100"/>
  </actuator>

  <keyframe>
    <!-- knees bent 0.4 rad (legs away from the straight-knee singularity), soles on the floor -->
    <key name="stand" qpos="0 0 1.0902 1 0 0 0
                             0 0 -0.2 0.4 -0.2 0
                             0 0 -0.2 0.4 -0.2 0"/>
  </keyframe>
</mujoco>
