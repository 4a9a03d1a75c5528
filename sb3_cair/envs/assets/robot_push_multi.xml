<?xml version="1.0" encoding="utf-8"?>
<!-- Robot Push Multi: the Fetch robot of Gymnasium-Robotics (robot.xml, shared.xml, meshes/: MIT, Farama
     Foundation, see LICENSE-gymnasium-robotics) pushes a ball to any of four goals at the corners of the work area.
     Goal marker positions are set by the environment from the gripper's start position. -->
<mujoco model="robot_push_multi">
	<compiler angle="radian" coordinate="local" meshdir="meshes" texturedir="textures"></compiler>
	<option timestep="0.002">
		<flag warmstart="enable"></flag>
	</option>

	<include file="shared.xml"></include>

	<asset>
		<material name="ball_mat" specular="0.3" shininess="0.5" reflectance="0" rgba="0.85 0.2 0.1 1"></material>
		<material name="goal_mat" specular="0" shininess="0" reflectance="0" rgba="0.1 0.7 0.2 0.45"></material>
	</asset>

	<worldbody>
		<geom name="floor0" pos="0.8 0.75 0" size="0.85 0.70 1" type="plane" condim="3" material="floor_mat"></geom>
		<body name="floor0" pos="0.8 0.75 0">
			<!-- The four goals: visible discs on the table (visual only, no collision). -->
			<site name="goal0" pos="0 0 0.4" size="0.05 0.001" rgba="0.1 0.7 0.2 0.5" type="cylinder"></site>
			<site name="goal1" pos="0 0 0.4" size="0.05 0.001" rgba="0.1 0.7 0.2 0.5" type="cylinder"></site>
			<site name="goal2" pos="0 0 0.4" size="0.05 0.001" rgba="0.1 0.7 0.2 0.5" type="cylinder"></site>
			<site name="goal3" pos="0 0 0.4" size="0.05 0.001" rgba="0.1 0.7 0.2 0.5" type="cylinder"></site>
		</body>

		<include file="robot.xml"></include>

		<body pos="1.3 0.75 0.2" name="table0">
			<geom size="0.25 0.35 0.2" type="box" mass="2000" material="table_mat"></geom>
		</body>

		<!-- The ball: a free sphere that rolls; rolling friction and damping make it come to rest. -->
		<body name="object0" pos="0.025 0.025 0.025">
			<joint name="object0:joint" type="free" damping="0.002"></joint>
			<geom name="object0" size="0.025" type="sphere" condim="6" friction="1 0.005 0.002" mass="0.5" material="ball_mat"></geom>
			<site name="object0" pos="0 0 0" size="0.02 0.02 0.02" rgba="0 0 0 0" type="sphere"></site>
		</body>

		<camera name="top" mode="fixed" pos="1.3 0.75 1.45" euler="0 0 1.5708" fovy="45"></camera>
		<light directional="true" ambient="0.2 0.2 0.2" diffuse="0.8 0.8 0.8" specular="0.3 0.3 0.3" castshadow="false" pos="0 0 4" dir="0 0 -1" name="light0"></light>
	</worldbody>

	<actuator></actuator>
</mujoco>
