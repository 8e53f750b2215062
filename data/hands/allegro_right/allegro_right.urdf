<?xml version="1.0"?>
<!-- Allegro v4 right hand: kinematics and collision geometry only, written for dexgrasp from the
     dimensions, joint origins and limits of the Drake allegro_hand_description model. -->
<robot name="allegro_right">
  <link name="hand_root"/>
  <joint name="root_to_base" type="fixed"><parent link="hand_root"/><child link="palm_link"/><origin xyz="0 0 0.095" rpy="0 0 0"/></joint>
  <link name="palm_link"><collision><origin xyz="-0.0093 0 -0.0475" rpy="0 0 0"/><geometry><box size="0.0408 0.1130 0.095"/></geometry></collision></link>
  <link name="link_0"><collision><origin xyz="0 0 0.0082" rpy="0 0 0"/><geometry><box size="0.0196 0.0275 0.0164"/></geometry></collision></link>
  <joint name="joint_0" type="revolute"><parent link="palm_link"/><child link="link_0"/><origin xyz="0 0.0435 -0.001542" rpy="-0.08726646255 0 0"/><axis xyz="0 0 1"/><limit lower="-0.47" upper="0.47" effort="0.7" velocity="7"/></joint>
  <link name="link_1"><collision><origin xyz="0 0 0.027" rpy="0 0 0"/><geometry><box size="0.0196 0.0275 0.054"/></geometry></collision></link>
  <joint name="joint_1" type="revolute"><parent link="link_0"/><child link="link_1"/><origin xyz="0 0 0.0164" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-0.196" upper="1.61" effort="0.7" velocity="7"/></joint>
  <link name="link_2"><collision><origin xyz="0 0 0.0192" rpy="0 0 0"/><geometry><box size="0.0196 0.0275 0.0384"/></geometry></collision></link>
  <joint name="joint_2" type="revolute"><parent link="link_1"/><child link="link_2"/><origin xyz="0 0 0.054" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-0.174" upper="1.709" effort="0.7" velocity="7"/></joint>
  <link name="link_3"><collision><origin xyz="0 0 0.01335" rpy="0 0 0"/><geometry><box size="0.0196 0.0275 0.0267"/></geometry></collision></link>
  <joint name="joint_3" type="revolute"><parent link="link_2"/><child link="link_3"/><origin xyz="0 0 0.0384" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-0.227" upper="1.618" effort="0.7" velocity="7"/></joint>
  <link name="link_3_tip"><collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.012"/></geometry></collision></link>
  <joint name="joint_3_tip" type="fixed"><parent link="link_3"/><child link="link_3_tip"/><origin xyz="0 0 0.0267" rpy="0 0 0"/></joint>
  <link name="link_4"><collision><origin xyz="0 0 0.0082" rpy="0 0 0"/><geometry><box size="0.0196 0.0275 0.0164"/></geometry></collision></link>
  <joint name="joint_4" type="revolute"><parent link="palm_link"/><child link="link_4"/><origin xyz="0 0 0.0007" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-0.47" upper="0.47" effort="0.7" velocity="7"/></joint>
  <link name="link_5"><collision><origin xyz="0 0 0.027" rpy="0 0 0"/><geometry><box size="0.0196 0.0275 0.054"/></geometry></collision></link>
  <joint name="joint_5" type="revolute"><parent link="link_4"/><child link="link_5"/><origin xyz="0 0 0.0164" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-0.196" upper="1.61" effort="0.7" velocity="7"/></joint>
  <link name="link_6"><collision><origin xyz="0 0 0.0192" rpy="0 0 0"/><geometry><box size="0.0196 0.0275 0.0384"/></geometry></collision></link>
  <joint name="joint_6" type="revolute"><parent link="link_5"/><child link="link_6"/><origin xyz="0 0 0.054" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-0.174" upper="1.709" effort="0.7" velocity="7"/></joint>
  <link name="link_7"><collision><origin xyz="0 0 0.01335" rpy="0 0 0"/><geometry><box size="0.0196 0.0275 0.0267"/></geometry></collision></link>
  <joint name="joint_7" type="revolute"><parent link="link_6"/><child link="link_7"/><origin xyz="0 0 0.0384" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-0.227" upper="1.618" effort="0.7" velocity="7"/></joint>
  <link name="link_7_tip"><collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.012"/></geometry></collision></link>
  <joint name="joint_7_tip" type="fixed"><parent link="link_7"/><child link="link_7_tip"/><origin xyz="0 0 0.0267" rpy="0 0 0"/></joint>
  <link name="link_8"><collision><origin xyz="0 0 0.0082" rpy="0 0 0"/><geometry><box size="0.0196 0.0275 0.0164"/></geometry></collision></link>
  <joint name="joint_8" type="revolute"><parent link="palm_link"/><child link="link_8"/><origin xyz="0 -0.0435 -0.001542" rpy="0.08726646255 0 0"/><axis xyz="0 0 1"/><limit lower="-0.47" upper="0.47" effort="0.7" velocity="7"/></joint>
  <link name="link_9"><collision><origin xyz="0 0 0.027" rpy="0 0 0"/><geometry><box size="0.0196 0.0275 0.054"/></geometry></collision></link>
  <joint name="joint_9" type="revolute"><parent link="link_8"/><child link="link_9"/><origin xyz="0 0 0.0164" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-0.196" upper="1.61" effort="0.7" velocity="7"/></joint>
  <link name="link_10"><collision><origin xyz="0 0 0.0192" rpy="0 0 0"/><geometry><box size="0.0196 0.0275 0.0384"/></geometry></collision></link>
  <joint name="joint_10" type="revolute"><parent link="link_9"/><child link="link_10"/><origin xyz="0 0 0.054" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-0.174" upper="1.709" effort="0.7" velocity="7"/></joint>
  <link name="link_11"><collision><origin xyz="0 0 0.01335" rpy="0 0 0"/><geometry><box size="0.0196 0.0275 0.0267"/></geometry></collision></link>
  <joint name="joint_11" type="revolute"><parent link="link_10"/><child link="link_11"/><origin xyz="0 0 0.0384" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-0.227" upper="1.618" effort="0.7" velocity="7"/></joint>
  <link name="link_11_tip"><collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.012"/></geometry></collision></link>
  <joint name="joint_11_tip" type="fixed"><parent link="link_11"/><child link="link_11_tip"/><origin xyz="0 0 0.0267" rpy="0 0 0"/></joint>
  <link name="link_12"><collision><origin xyz="-0.0179 0.009 0.0145" rpy="0 0 0"/><geometry><box size="0.0358 0.034 0.0455"/></geometry></collision></link>
  <joint name="joint_12" type="revolute"><parent link="palm_link"/><child link="link_12"/><origin xyz="-0.0182 0.019333 -0.045987" rpy="0 -1.65806278845 -1.5707963259"/><axis xyz="-1 0 0"/><limit lower="0.263" upper="1.396" effort="0.7" velocity="7"/></joint>
  <link name="link_13"><collision><origin xyz="0 0 0.00885" rpy="0 0 0"/><geometry><box size="0.0196 0.0275 0.0177"/></geometry></collision></link>
  <joint name="joint_13" type="revolute"><parent link="link_12"/><child link="link_13"/><origin xyz="-0.027 0.005 0.0399" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-0.105" upper="1.163" effort="0.7" velocity="7"/></joint>
  <link name="link_14"><collision><origin xyz="0 0 0.0257" rpy="0 0 0"/><geometry><box size="0.0196 0.0275 0.0514"/></geometry></collision></link>
  <joint name="joint_14" type="revolute"><parent link="link_13"/><child link="link_14"/><origin xyz="0 0 0.0177" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-0.189" upper="1.644" effort="0.7" velocity="7"/></joint>
  <link name="link_15"><collision><origin xyz="0 0 0.02115" rpy="0 0 0"/><geometry><box size="0.0196 0.0275 0.0423"/></geometry></collision></link>
  <joint name="joint_15" type="revolute"><parent link="link_14"/><child link="link_15"/><origin xyz="0 0 0.0514" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-0.162" upper="1.719" effort="0.7" velocity="7"/></joint>
  <link name="link_15_tip"><collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.012"/></geometry></collision></link>
  <joint name="joint_15_tip" type="fixed"><parent link="link_15"/><child link="link_15_tip"/><origin xyz="0 0 0.0423" rpy="0 0 0"/></joint>
</robot>
