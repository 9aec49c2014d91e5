<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fetches a MaryTTS 5.2.1 server (the paper's OpenMARY) and its English female HSMM voice
  from Maven Central into target/dependency/ (git-ignored via the cache directory):

    mvn -q -f tools/marytts/pom.xml -DoutputDirectory=../../.cache/marytts/lib \
        dependency:copy-dependencies

  tools/marytts/start.sh does this on demand and starts the server. Nothing is compiled.
-->
<project xmlns="http://maven.apache.org/POM/4.0.0"
         xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
         xsi:schemaLocation="http://maven.apache.org/POM/4.0.0 http://maven.apache.org/xsd/maven-4.0.0.xsd">
  <modelVersion>4.0.0</modelVersion>
  <groupId>hmjax</groupId>
  <artifactId>hmjax-marytts-server</artifactId>
  <version>1</version>
  <packaging>pom</packaging>

  <properties>
    <marytts.version>5.2.1</marytts.version>
    <project.build.sourceEncoding>UTF-8</project.build.sourceEncoding>
  </properties>

  <dependencyManagement>
    <dependencies>
      <!-- 1.9.3 (what marytts 5.2.1 asks for) is not served; 1.9.4 is. -->
      <dependency>
        <groupId>de.dfki.lt.jtok</groupId>
        <artifactId>jtok-core</artifactId>
        <version>1.9.4</version>
      </dependency>
    </dependencies>
  </dependencyManagement>

  <dependencies>
    <dependency>
      <groupId>de.dfki.mary</groupId>
      <artifactId>marytts-runtime</artifactId>
      <version>${marytts.version}</version>
      <exclusions>
        <!-- Not served and unused by the server. -->
        <exclusion><groupId>com.twmacinta</groupId><artifactId>fast-md5</artifactId></exclusion>
        <exclusion><groupId>gov.nist.math</groupId><artifactId>Jampack</artifactId></exclusion>
      </exclusions>
    </dependency>
    <dependency>
      <groupId>de.dfki.mary</groupId>
      <artifactId>marytts-lang-en</artifactId>
      <version>${marytts.version}</version>
      <exclusions>
        <exclusion><groupId>com.twmacinta</groupId><artifactId>fast-md5</artifactId></exclusion>
        <exclusion><groupId>gov.nist.math</groupId><artifactId>Jampack</artifactId></exclusion>
      </exclusions>
    </dependency>
    <dependency>
      <groupId>de.dfki.mary</groupId>
      <artifactId>voice-cmu-slt-hsmm</artifactId>
      <version>${marytts.version}</version>
      <exclusions>
        <exclusion><groupId>com.twmacinta</groupId><artifactId>fast-md5</artifactId></exclusion>
        <exclusion><groupId>gov.nist.math</groupId><artifactId>Jampack</artifactId></exclusion>
      </exclusions>
    </dependency>
  </dependencies>
</project>
