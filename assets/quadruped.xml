<!--
  zmpwalk quadruped: trunk `trunk` 0.6 m long, 12 joints (hip abduction about x, hip flexion
  about y, knee about y per leg), sphere feet of radius 0.025 m on the bodies FL_foot, FR_foot,
  RL_foot, RR_foot (point contacts). Knees point backward (the standing pose has hip flexion
  0.8 rad, knee -1.6 rad). Collision filter as in biped.xml: robot geoms contype=2
  conaffinity=0, the world contype=1 conaffinity=2.
-->
<mujoco model="zmpwalk_quadruped">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.0005" gravity="0 0 -9.81" integrator="implicitfast"/>

  <default>
    <joint damping="0.3" armature="0.01" limited="true"/>
    <geom contype="2" conaffinity="0" condim="3" friction="1.0 0.005 0.0001" rgba="0.7 0.7 0.75 1"/>
    <motor ctrllimited="true"/>
    <default class="abduction">
      <joint axis="1 0 0" range="-0.8 0.8"/>
    </default>
    <default class="hip">
      <joint axis="0 1 0" range="-1.5 2.5"/>
    </default>
    <default class="knee">
      <joint axis="0 1 0" range="-2.6 -0.3"/>
    </default>
    <default class="thigh">
      <geom type="capsule" fromto="0 0 0 0 0 -0.25" size="0.025" mass="1.2"/>
    </default>
    <default class="calf">
      <geom type="capsule" fromto="0 0 0 0 0 -0.25" size="0.015" mass="0.3"/>
    </default>
    <default class="hipmotor">
      <geom type="cylinder" size="0.04 0.03" quat="0.7071068 0.7071068 0 0" mass="1.0"/>
    </default>
    <default class="foot">
      <geom type="sphere" size="0.025" mass="0.06" rgba="0.2 0.2 0.2 1"/>
    </default>
  </default>

  <worldbody>
    <light pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="20 20 0.1" contype="1" conaffinity="2" rgba="0.8 0.85 0.8 1"/>

    <body name="trunk" pos="0 0 0.37329">
      <freejoint name="root"/>
      <geom name="trunk" type="box" size="0.3 0.1 0.06" mass="15"/>

      <body name="FL_hip" pos="0.25 0.1 0">
        <joint name="FL_hip_abduction" class="abduction"/>
        <geom name="FL_hip" class="hipmotor"/>
        <body name="FL_thigh" pos="0 0.05 0">
          <joint name="FL_hip_flexion" class="hip"/>
          <geom name="FL_thigh" class="thigh"/>
          <body name="FL_calf" pos="0 0 -0.25">
            <joint name="FL_knee" class="knee"/>
            <geom name="FL_calf" class="calf"/>
            <body name="FL_foot" pos="0 0 -0.25">
              <geom name="FL_foot" class="foot"/>
            </body>
          </body>
        </body>
      </body>

      <body name="FR_hip" pos="0.25 -0.1 0">
        <joint name="FR_hip_abduction" class="abduction"/>
        <geom name="FR_hip" class="hipmotor"/>
        <body name="FR_thigh" pos="0 -0.05 0">
          <joint name="FR_hip_flexion" class="hip"/>
          <geom name="FR_thigh" class="thigh"/>
          <body name="FR_calf" pos="0 0 -0.25">
            <joint name="FR_knee" class="knee"/>
            <geom name="FR_calf" class="calf"/>
            <body name="FR_foot" pos="0 0 -0.25">
              <geom name="FR_foot" class="foot"/>
            </body>
          </body>
        </body>
      </body>

      <body name="RL_hip" pos="-0.25 0.1 0">
        <joint name="RL_hip_abduction" class="abduction"/>
        <geom name="RL_hip" class="hipmotor"/>
        <body name="RL_thigh" pos="0 0.05 0">
          <joint name="RL_hip_flexion" class="hip"/>
          <geom name="RL_thigh" class="thigh"/>
          <body name="RL_calf" pos="0 0 -0.25">
            <joint name="RL_knee" class="knee"/>
            <geom name="RL_calf" class="calf"/>
            <body name="RL_foot" pos="0 0 -0.25">
              <geom name="RL_foot" class="foot"/>
            </body>
          </body>
        </body>
      </body>

      <body name="RR_hip" pos="-0.25 -0.1 0">
        <joint name="RR_hip_abduction" class="abduction"/>
        <geom name="RR_hip" class="hipmotor"/>
        <body name="RR_thigh" pos="0 -0.05 0">
          <joint name="RR_hip_flexion" class="hip"/>
          <geom name="RR_thigh" class="thigh"/>
          <body name="RR_calf" pos="0 0 -0.25">
            <joint name="RR_knee" class="knee"/>
            <geom name="RR_calf" class="calf"/>
            <body name="RR_foot" pos="0 0 -0.25">
              <geom name="RR_foot" class="foot"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- torque limits [N m] as on 20-30 kg research quadrupeds -->
    <motor name="FL_hip_abduction" joint="FL_hip_abduction" ctrlrange="-40 40"/>
    <motor name="FL_hip_flexion" joint="FL_hip_flexion" ctrlrange="-40 40"/>
    <motor name="FL_knee" joint="FL_knee" ctrlrange="-60 60"/>
    <motor name="FR_hip_abduction" joint="FR_hip_abduction" ctrlrange="-40 40"/>
    <motor name="FR_hip_flexion" joint="FR_hip_flexion" ctrlrange="-40 40"/>
    <motor name="FR_knee" joint="FR_knee" ctrlrange="-60 60"/>
    <motor name="RL_hip_abduction" joint="RL_hip_abduction" ctrlrange="-40 40"/>
    <motor name="RL_hip_flexion" joint="RL_hip_flexion" ctrlrange="-40 40"/>
    <motor name="RL_knee" joint="RL_knee" ctrlrange="-60 60"/>
    <motor name="RR_hip_abduction" joint="RR_hip_abduction" ctrlrange="-40 40"/>
    <motor name="RR_hip_flexion" joint="RR_hip_flexion" ctrlrange="-40 40"/>
    <motor name="RR_knee" joint="RR_knee" ctrlrange="-60 60"/>
  </actuator>

  <keyframe>
    <key name="stand" qpos="0 0 0.37329 1 0 0 0
                             0 0.8 -1.6  0 0.8 -1.6  0 0.8 -1.6  0 0.8 -1.6"/>
  </keyframe>
</mujoco>
