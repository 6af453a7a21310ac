<?xml version="1.0"?>
<!-- Generated from params.toml by sitl/aircraft.py (its write option). Do not edit. -->
<fdm_config name="fosmc_quad" version="2.0" release="BETA">
  <fileheader>
    <author>fosmc-link</author>
    <description>Plus-configuration quadrotor of Shi et al., IEEE Access 8 (2020), Table 1 and Eq. 1-7</description>
  </fileheader>
  <metrics>
    <wingarea unit="M2">0.21529600000000002</wingarea>
    <wingspan unit="M">0.464</wingspan>
    <chord unit="M">0.464</chord>
    <htailarea>0</htailarea> <htailarm>0</htailarm>
    <vtailarea>0</vtailarea> <vtailarm>0</vtailarm>
    <location name="AERORP" unit="M"> <x>0</x> <y>0</y> <z>0</z> </location>
    <location name="EYEPOINT" unit="M"> <x>0</x> <y>0</y> <z>0</z> </location>
    <location name="VRP" unit="M"> <x>0</x> <y>0</y> <z>0</z> </location>
  </metrics>
  <mass_balance>
    <ixx unit="SLUG*FT2">0.004631890233603379</ixx>
    <iyy unit="SLUG*FT2">0.004631890233603379</iyy>
    <izz unit="SLUG*FT2">0.004631890233603379</izz>
    <ixy unit="SLUG*FT2">0</ixy> <ixz unit="SLUG*FT2">0</ixz> <iyz unit="SLUG*FT2">0</iyz>
    <emptywt unit="LBS">1.1684499895798512</emptywt>
    <location name="CG" unit="M"> <x>0</x> <y>0</y> <z>0</z> </location>
  </mass_balance>
  <ground_reactions>
    <contact type="STRUCTURE" name="foot1">
      <location unit="M"> <x>-0.232</x> <y>0.0</y> <z>-0.05</z> </location>
      <static_friction>0.8</static_friction>
      <dynamic_friction>0.5</dynamic_friction>
      <spring_coeff unit="LBS/FT">34.26088292839588</spring_coeff>
      <damping_coeff unit="LBS/FT/SEC">1.0278264878518764</damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="foot2">
      <location unit="M"> <x>0.0</x> <y>0.232</y> <z>-0.05</z> </location>
      <static_friction>0.8</static_friction>
      <dynamic_friction>0.5</dynamic_friction>
      <spring_coeff unit="LBS/FT">34.26088292839588</spring_coeff>
      <damping_coeff unit="LBS/FT/SEC">1.0278264878518764</damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="foot3">
      <location unit="M"> <x>0.232</x> <y>0.0</y> <z>-0.05</z> </location>
      <static_friction>0.8</static_friction>
      <dynamic_friction>0.5</dynamic_friction>
      <spring_coeff unit="LBS/FT">34.26088292839588</spring_coeff>
      <damping_coeff unit="LBS/FT/SEC">1.0278264878518764</damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="foot4">
      <location unit="M"> <x>0.0</x> <y>-0.232</y> <z>-0.05</z> </location>
      <static_friction>0.8</static_friction>
      <dynamic_friction>0.5</dynamic_friction>
      <spring_coeff unit="LBS/FT">34.26088292839588</spring_coeff>
      <damping_coeff unit="LBS/FT/SEC">1.0278264878518764</damping_coeff>
    </contact>
  </ground_reactions>
  <propulsion/>
  <system name="motors">
    <!-- Inputs: normalised commands u in [0, 1]; Omega = u * omega_max. The optional
         motor lag is applied to u by sitl.plant, which can start it in equilibrium. -->
    <property value="0">fcs/motor-cmd-norm[0]</property>
    <property value="0">fcs/motor-cmd-norm[1]</property>
    <property value="0">fcs/motor-cmd-norm[2]</property>
    <property value="0">fcs/motor-cmd-norm[3]</property>
    <channel name="rotor speeds">
      <pure_gain name="rotor1-omega-cmd">
        <input>fcs/motor-cmd-norm[0]</input>
        <gain>400.0</gain>
        <clipto> <min>0</min> <max>400.0</max> </clipto>
        <output>propulsion/rotor[0]/omega-rad_s</output>
      </pure_gain>
      <pure_gain name="rotor2-omega-cmd">
        <input>fcs/motor-cmd-norm[1]</input>
        <gain>400.0</gain>
        <clipto> <min>0</min> <max>400.0</max> </clipto>
        <output>propulsion/rotor[1]/omega-rad_s</output>
      </pure_gain>
      <pure_gain name="rotor3-omega-cmd">
        <input>fcs/motor-cmd-norm[2]</input>
        <gain>400.0</gain>
        <clipto> <min>0</min> <max>400.0</max> </clipto>
        <output>propulsion/rotor[2]/omega-rad_s</output>
      </pure_gain>
      <pure_gain name="rotor4-omega-cmd">
        <input>fcs/motor-cmd-norm[3]</input>
        <gain>400.0</gain>
        <clipto> <min>0</min> <max>400.0</max> </clipto>
        <output>propulsion/rotor[3]/omega-rad_s</output>
      </pure_gain>
      <fcs_function name="rotor-omega-sum">
        <description>Omega_r = sum (-1)^i Omega_i (Eq. 7)</description>
        <function> <sum>
          <product> <value>-1.0</value> <property>propulsion/rotor[0]/omega-rad_s</property> </product>
          <product> <value>1.0</value> <property>propulsion/rotor[1]/omega-rad_s</property> </product>
          <product> <value>-1.0</value> <property>propulsion/rotor[2]/omega-rad_s</property> </product>
          <product> <value>1.0</value> <property>propulsion/rotor[3]/omega-rad_s</property> </product>
        </sum> </function>
        <output>propulsion/rotor-omega-sum-rad_s</output>
      </fcs_function>
      <fcs_function name="rotor-omega-total">
        <description>sum Omega_i, the rotor drag's factor ([aero])</description>
        <function> <sum>
          <property>propulsion/rotor[0]/omega-rad_s</property>
          <property>propulsion/rotor[1]/omega-rad_s</property>
          <property>propulsion/rotor[2]/omega-rad_s</property>
          <property>propulsion/rotor[3]/omega-rad_s</property>
        </sum> </function>
        <output>propulsion/rotor-omega-total-rad_s</output>
      </fcs_function>
    </channel>
  </system>
  <external_reactions>
    <property value="0">disturbance/force-north-n</property>
    <property value="0">disturbance/force-east-n</property>
    <property value="0">disturbance/force-down-n</property>
    <property value="0">disturbance/moment-roll-n_m</property>
    <property value="0">disturbance/moment-pitch-n_m</property>
    <property value="0">disturbance/moment-yaw-n_m</property>
    <force name="rotor-thrust" frame="BODY">
      <!-- Eq. 1 U_1: the four rotors' thrust, along body -z, at the CG; the moments of
           their arms are the roll and pitch terms below -->
      <function> <sum>
        <product> <value>7.036519919020939e-06</value>
          <property>propulsion/rotor[0]/omega-rad_s</property>
          <property>propulsion/rotor[0]/omega-rad_s</property> </product>
        <product> <value>7.036519919020939e-06</value>
          <property>propulsion/rotor[1]/omega-rad_s</property>
          <property>propulsion/rotor[1]/omega-rad_s</property> </product>
        <product> <value>7.036519919020939e-06</value>
          <property>propulsion/rotor[2]/omega-rad_s</property>
          <property>propulsion/rotor[2]/omega-rad_s</property> </product>
        <product> <value>7.036519919020939e-06</value>
          <property>propulsion/rotor[3]/omega-rad_s</property>
          <property>propulsion/rotor[3]/omega-rad_s</property> </product>
        <product> <value>1.5897049678775688e-05</value>
          <property>propulsion/rotor-omega-total-rad_s</property> <property>velocities/w-aero-fps</property> </product>
      </sum> </function>
      <location unit="M"> <x>0</x> <y>0</y> <z>0</z> </location>
      <direction> <x>0</x> <y>0</y> <z>-1</z> </direction>
    </force>
    <force name="aero-drag-x" frame="BODY">
      <function>
        <product> <value>-8.15409013695822e-06</value>
          <property>propulsion/rotor-omega-total-rad_s</property> <property>velocities/u-aero-fps</property> </product>
      </function>
      <location unit="M"> <x>0</x> <y>0</y> <z>0</z> </location>
      <direction> <x>1</x> <y>0</y> <z>0</z> </direction>
    </force>
    <force name="aero-drag-y" frame="BODY">
      <function>
        <product> <value>-8.15409013695822e-06</value>
          <property>propulsion/rotor-omega-total-rad_s</property> <property>velocities/v-aero-fps</property> </product>
      </function>
      <location unit="M"> <x>0</x> <y>0</y> <z>0</z> </location>
      <direction> <x>0</x> <y>1</y> <z>0</z> </direction>
    </force>
    <force name="drag-and-disturbance-north" frame="LOCAL">
      <function> <sum>
        <product> <value>-3.814606705247598e-05</value>
          <difference> <property>velocities/v-north-fps</property>
            <property>atmosphere/total-wind-north-fps</property> </difference>
        </product>
        <product> <value>0.2248089430997105</value>
          <property>disturbance/force-north-n</property> </product>
      </sum> </function>
      <location unit="M"> <x>0</x> <y>0</y> <z>0</z> </location>
      <direction> <x>1</x> <y>0</y> <z>0</z> </direction>
    </force>
    <force name="drag-and-disturbance-east" frame="LOCAL">
      <function> <sum>
        <product> <value>-3.814606705247598e-05</value>
          <difference> <property>velocities/v-east-fps</property>
            <property>atmosphere/total-wind-east-fps</property> </difference>
        </product>
        <product> <value>0.2248089430997105</value>
          <property>disturbance/force-east-n</property> </product>
      </sum> </function>
      <location unit="M"> <x>0</x> <y>0</y> <z>0</z> </location>
      <direction> <x>0</x> <y>1</y> <z>0</z> </direction>
    </force>
    <force name="drag-and-disturbance-down" frame="LOCAL">
      <function> <sum>
        <product> <value>-4.347706043613437e-05</value>
          <difference> <property>velocities/v-down-fps</property>
            <property>atmosphere/total-wind-down-fps</property> </difference>
        </product>
        <product> <value>0.2248089430997105</value>
          <property>disturbance/force-down-n</property> </product>
      </sum> </function>
      <location unit="M"> <x>0</x> <y>0</y> <z>0</z> </location>
      <direction> <x>0</x> <y>0</y> <z>1</z> </direction>
    </force>
    <moment name="roll" frame="BODY">
      <function> <sum>
        <product> <value>-5.355881303191791e-06</value>
          <property>propulsion/rotor[1]/omega-rad_s</property>
          <property>propulsion/rotor[1]/omega-rad_s</property> </product>
        <product> <value>5.355881303191791e-06</value>
          <property>propulsion/rotor[3]/omega-rad_s</property>
          <property>propulsion/rotor[3]/omega-rad_s</property> </product>
        <product> <value>0.0014751242985545309</value>
          <property>velocities/q-rad_sec</property>
          <property>propulsion/rotor-omega-sum-rad_s</property> </product>
        <product> <value>-0.00041060084850265367</value>
          <property>velocities/p-rad_sec</property>
          <abs><property>velocities/p-rad_sec</property></abs> </product>
        <product> <value>0.7375621492772654</value>
          <property>disturbance/moment-roll-n_m</property> </product>
      </sum> </function>
      <direction> <x>1</x> <y>0</y> <z>0</z> </direction>
    </moment>
    <moment name="pitch" frame="BODY">
      <function> <sum>
        <product> <value>5.355881303191791e-06</value>
          <property>propulsion/rotor[0]/omega-rad_s</property>
          <property>propulsion/rotor[0]/omega-rad_s</property> </product>
        <product> <value>-5.355881303191791e-06</value>
          <property>propulsion/rotor[2]/omega-rad_s</property>
          <property>propulsion/rotor[2]/omega-rad_s</property> </product>
        <product> <value>-0.0014751242985545309</value>
          <property>velocities/p-rad_sec</property>
          <property>propulsion/rotor-omega-sum-rad_s</property> </product>
        <product> <value>-0.00041060084850265367</value>
          <property>velocities/q-rad_sec</property>
          <abs><property>velocities/q-rad_sec</property></abs> </product>
        <product> <value>0.7375621492772654</value>
          <property>disturbance/moment-pitch-n_m</property> </product>
      </sum> </function>
      <direction> <x>0</x> <y>1</y> <z>0</z> </direction>
    </moment>
    <moment name="yaw" frame="BODY">
      <function> <sum>
        <product> <value>5.53171611957949e-07</value>
          <property>propulsion/rotor[0]/omega-rad_s</property>
          <property>propulsion/rotor[0]/omega-rad_s</property> </product>
        <product> <value>-5.53171611957949e-07</value>
          <property>propulsion/rotor[1]/omega-rad_s</property>
          <property>propulsion/rotor[1]/omega-rad_s</property> </product>
        <product> <value>5.53171611957949e-07</value>
          <property>propulsion/rotor[2]/omega-rad_s</property>
          <property>propulsion/rotor[2]/omega-rad_s</property> </product>
        <product> <value>-5.53171611957949e-07</value>
          <property>propulsion/rotor[3]/omega-rad_s</property>
          <property>propulsion/rotor[3]/omega-rad_s</property> </product>
        <product> <value>-0.0004679831837164249</value>
          <property>velocities/r-rad_sec</property>
          <abs><property>velocities/r-rad_sec</property></abs> </product>
        <product> <value>0.7375621492772654</value>
          <property>disturbance/moment-yaw-n_m</property> </product>
      </sum> </function>
      <direction> <x>0</x> <y>0</y> <z>1</z> </direction>
    </moment>
  </external_reactions>
  <aerodynamics>
    <!-- Every aerodynamic effect is an external reaction; JSBSim needs this element. -->
    <axis name="DRAG"/>
    <axis name="SIDE"/>
    <axis name="LIFT"/>
    <axis name="ROLL"/>
    <axis name="PITCH"/>
    <axis name="YAW"/>
  </aerodynamics>
</fdm_config>
